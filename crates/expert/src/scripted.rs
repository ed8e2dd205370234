//! The scripted experts as the guide's [`Demonstrator`]: one expert per intention, seeded, with
//! optional action noise.

use crate::experts::{Expert, expert_for};
use crate::guide::Demonstrator;
use lfgp_sim::{OBS_DIM, Task};

/// Scripted experts for every task.
pub struct ScriptedDemonstrator {
    noise: f32,
    seed: u64,
    intentions: u64,
    current: Option<(Task, Box<dyn Expert>)>,
}

impl ScriptedDemonstrator {
    /// Experts with this action-noise level (standard deviation, 0 for none), seeded.
    pub fn new(noise: f32, seed: u64) -> ScriptedDemonstrator {
        ScriptedDemonstrator { noise, seed, intentions: 0, current: None }
    }
}

impl Demonstrator for ScriptedDemonstrator {
    fn begin(&mut self, task: Task, obs: &[f32; OBS_DIM]) {
        let mut expert = expert_for(task, self.noise, self.seed.wrapping_add(self.intentions));
        self.intentions += 1;
        expert.reset(obs);
        self.current = Some((task, expert));
    }

    fn act(&mut self, task: Task, obs: &[f32; OBS_DIM]) -> [f32; 4] {
        if self.current.as_ref().is_none_or(|(t, _)| *t != task) {
            self.begin(task, obs);
        }
        let (_, expert) = self.current.as_mut().expect("begun above");
        let action = expert.act(obs);
        expert.applied(&action);
        action
    }

    fn source(&self) -> String {
        "expert:scripted".to_string()
    }
}
