use thiserror::Error;

/// What can go wrong building or running the environment.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SimError {
    /// The robot description does not parse or lacks a part the simulator needs.
    #[error("robot description: {0}")]
    Urdf(String),
    /// A reset variant that does not exist.
    #[error("unknown reset variant '{0}' (expected \"\" or \"unstack_stack\")")]
    UnknownVariant(String),
    /// A task name that does not exist.
    #[error(
        "unknown task '{0}' (expected one of open_gripper, close_gripper, stack, unstack_stack, bring, insert, lift, reach, move_object, unstack)"
    )]
    UnknownTask(String),
    /// An action containing NaN or infinity.
    #[error("action {0:?} is not finite")]
    NonFiniteAction([f32; 4]),
    /// A simulation worker thread could not be started.
    #[error("cannot start a simulation thread: {0}")]
    Thread(String),
}

/// `Result` with [`SimError`].
pub type Result<T> = std::result::Result<T, SimError>;
