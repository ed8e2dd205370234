//! Benchmarks of the bag path, as library functions (`lfgp bench bag` prints them).
//! Targets on a release build: record ≥ 200k messages/s to disk with nothing lost, read
//! ≥ 1 M observations/s into expert buffers.

use crate::error::{Error, Result};
use crate::qos::Qos;
use crate::writer::{BagWriter, WriterOptions};
use lfgp_msgs::msg::{Command, Observation, StepId};
use lfgp_msgs::std_msgs::msg::Header;
use std::path::Path;
use std::time::Instant;

/// Steps per synthetic episode.
const EPISODE_STEPS: u32 = 100;
/// Labels the synthetic commands cycle through, one per episode.
const TASKS: [&str; 6] = ["open_gripper", "close_gripper", "stack", "lift", "reach", "move_object"];

/// A deterministic demonstration stream: observation `i` of the episode, then the command that
/// answers it. Values are smooth in time with a little noise, like joint and pose data.
pub struct DemoStream {
    obs: Observation,
    cmd: Command,
    noise: u64,
    index: u64,
}

impl DemoStream {
    /// Starts at episode 0, step 0, for environment `env`.
    pub fn new(env: &str) -> Self {
        let id = StepId { env: env.to_string(), episode: 0, step: 0 };
        let header = Header { frame_id: "base_link".into(), ..Default::default() };
        DemoStream {
            obs: Observation { header: header.clone(), id: id.clone(), ..Default::default() },
            cmd: Command { header, id, source: "expert:scripted".into(), ..Default::default() },
            noise: 0x9E37_79B9_7F4A_7C15,
            index: 0,
        }
    }

    /// The next (observation, command) pair and its time in ns (50 Hz from 1.76e18).
    pub fn next_pair(&mut self) -> (&Observation, &Command, u64) {
        let episode = self.index / u64::from(EPISODE_STEPS);
        let step = (self.index % u64::from(EPISODE_STEPS)) as u32;
        let t = 1_760_000_000_000_000_000 + self.index * 20_000_000;
        let phase = step as f32 * 0.05;
        for (i, v) in self.obs.state.iter_mut().enumerate() {
            self.noise = self.noise.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let jitter = ((self.noise >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 1e-5;
            *v = (i as f32 * 0.1 + phase).fract() + jitter;
        }
        let sec = (t / 1_000_000_000) as i32;
        let nanosec = (t % 1_000_000_000) as u32;
        for (h, id) in [(&mut self.obs.header, &mut self.obs.id), (&mut self.cmd.header, &mut self.cmd.id)] {
            h.stamp.sec = sec;
            h.stamp.nanosec = nanosec;
            id.episode = episode;
            id.step = step;
        }
        self.obs.truncated = step + 1 == EPISODE_STEPS;
        self.cmd.action = [phase.sin(), phase.cos(), 0.1, if step < 50 { -1.0 } else { 1.0 }];
        if step == 0 || self.cmd.task.is_empty() {
            self.cmd.task = TASKS[(episode % TASKS.len() as u64) as usize].to_string();
        }
        self.index += 1;
        (&self.obs, &self.cmd, t)
    }
}

/// Records `n_messages` (half observations, half commands) into the new bag directory `dir`
/// with the default options (zstd), `finish` included in the time, then checks that the bag
/// holds all of them. Returns (messages per second, bytes on disk).
pub fn record(n_messages: u64, dir: &Path) -> Result<(f64, u64)> {
    let mut bag = BagWriter::create(dir, WriterOptions::default().custom("protocol", "bench"))?;
    bag.add_topic::<Observation>("/lfgp/observation", Qos::for_lfgp_topic("observation"))?;
    bag.add_topic::<Command>("/lfgp/command", Qos::for_lfgp_topic("command"))?;
    let mut demo = DemoStream::new("/lfgp");
    let start = Instant::now();
    let mut written = 0;
    while written < n_messages {
        let (obs, cmd, t) = demo.next_pair();
        bag.write("/lfgp/observation", obs, t + 150_000, t)?;
        written += 1;
        if written < n_messages {
            bag.write("/lfgp/command", cmd, t + 300_000, t + 200_000)?;
            written += 1;
        }
    }
    let meta = bag.finish()?;
    let seconds = start.elapsed().as_secs_f64().max(1e-9);
    if meta.message_count != n_messages {
        return Err(Error::Rule {
            file: dir.to_path_buf(),
            offset: None,
            rule: format!("the bag holds {} of {n_messages} messages written", meta.message_count),
        });
    }
    let mut bytes = 0;
    for f in &meta.relative_file_paths {
        let p = dir.join(f);
        bytes += std::fs::metadata(&p).map_err(crate::error::io("stat", &p))?.len();
    }
    Ok((n_messages as f64 / seconds, bytes))
}

/// Reads the bag at `dir` into expert buffers ([`crate::read_expert_buffers`]) and returns
/// observations decoded per second.
pub fn read(dir: &Path) -> Result<f64> {
    let start = Instant::now();
    let data = crate::read_expert_buffers(&[dir])?;
    let seconds = start.elapsed().as_secs_f64().max(1e-9);
    Ok(data.stats.observations as f64 / seconds)
}
