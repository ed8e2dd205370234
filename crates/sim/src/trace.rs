//! A record of one episode for a picture (`lfgp-report` draws it): the tool's and blocks' paths,
//! the gripper commands and labelled events.

/// What happened in one episode, in the robot base frame (metres).
#[derive(Clone, Debug, Default)]
pub struct EpisodeTrace {
    /// Picture title, e.g. "seed 3 · stack · scripted expert".
    pub title: String,
    /// Tool (gripper) position per control step.
    pub ee: Vec<[f32; 3]>,
    /// Blue block centre per step.
    pub blue: Vec<[f32; 3]>,
    /// Green block centre per step.
    pub green: Vec<[f32; 3]>,
    /// Commanded gripper state per step (`true` = closed); missing steps count as open.
    pub gripper_closed: Vec<bool>,
    /// Labelled steps, e.g. `(143, "lift success")`, marked on the gripper path.
    pub events: Vec<(usize, String)>,
}
