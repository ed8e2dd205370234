//! The task vocabulary of the LfGP Panda play environment and the task list of every main task,
//! in the original code's task index order (`rl_sandbox/examples/lfgp/run_lfgp.py`; the paper's
//! section 5). Index 2 of a list is always its main task.

use std::fmt;

/// The task vocabulary (snake_case names as in the message contract).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Task {
    /// Open the gripper near a cube while nearly still.
    OpenGripper,
    /// Close the gripper near a cube while nearly still.
    CloseGripper,
    /// Stack blue on green.
    Stack,
    /// Unstack-Stack main task: green starts on blue; end with blue on green.
    UnstackStack,
    /// Bring blue onto the blue coaster.
    Bring,
    /// Insert blue into the blue slot.
    Insert,
    /// Lift blue.
    Lift,
    /// Reach blue with the EE.
    Reach,
    /// Move blue smoothly.
    MoveObject,
    /// Auxiliary task of the Unstack-Stack expert: green off blue, onto the tray.
    Unstack,
}

impl Task {
    /// Every task, in declaration order.
    pub const ALL: [Task; 10] = [
        Task::OpenGripper,
        Task::CloseGripper,
        Task::Stack,
        Task::UnstackStack,
        Task::Bring,
        Task::Insert,
        Task::Lift,
        Task::Reach,
        Task::MoveObject,
        Task::Unstack,
    ];

    /// The snake_case name used in messages, bags, params and the CLI.
    pub fn name(self) -> &'static str {
        match self {
            Task::OpenGripper => "open_gripper",
            Task::CloseGripper => "close_gripper",
            Task::Stack => "stack",
            Task::UnstackStack => "unstack_stack",
            Task::Bring => "bring",
            Task::Insert => "insert",
            Task::Lift => "lift",
            Task::Reach => "reach",
            Task::MoveObject => "move_object",
            Task::Unstack => "unstack",
        }
    }

    /// The task with exactly this snake_case name, or `None`.
    pub fn from_name(name: &str) -> Option<Task> {
        Task::ALL.into_iter().find(|task| task.name() == name)
    }
}

impl fmt::Display for Task {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The task list of a main task, in the reference "Task index order" (index 2 is the main task):
/// stack, unstack_stack and bring → [open, close, main, lift, reach, move_object];
/// insert → [open, close, insert, bring, lift, reach, move_object].
///
/// Any other main task (e.g. lift or reach as a small main task) gives [open, close, main, then
/// those of lift, reach, move_object not already listed]. Decision: open_gripper or close_gripper
/// as main then appears twice, so that index 2 is still the main task.
pub fn task_list(main: Task) -> Vec<Task> {
    let mut tasks = vec![Task::OpenGripper, Task::CloseGripper, main];
    if main == Task::Insert {
        tasks.push(Task::Bring);
    }
    tasks.extend([Task::Lift, Task::Reach, Task::MoveObject].into_iter().filter(|&t| t != main));
    tasks
}

/// The task list of the Unstack-Stack *expert*, which adds the auxiliary unstack:
/// [open, close, unstack_stack, unstack, lift, reach, move_object].
pub fn unstack_stack_expert_tasks() -> Vec<Task> {
    let mut tasks = task_list(Task::UnstackStack);
    tasks.insert(3, Task::Unstack);
    tasks
}

/// The main tasks a run, a node or a params file may name: the paper's four and three small ones.
pub const MAIN_TASKS: [Task; 7] = [Task::Stack, Task::UnstackStack, Task::Bring, Task::Insert, Task::Lift, Task::Reach, Task::MoveObject];

/// The paper's four main tasks.
pub const PAPER_MAIN_TASKS: [Task; 4] = [Task::Stack, Task::UnstackStack, Task::Bring, Task::Insert];

/// The names of [`MAIN_TASKS`], for parameter choices.
pub fn main_task_names() -> Vec<&'static str> {
    MAIN_TASKS.iter().map(|t| t.name()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_lists_follow_reference_order() {
        use Task::*;
        assert_eq!(task_list(Stack), [OpenGripper, CloseGripper, Stack, Lift, Reach, MoveObject]);
        assert_eq!(task_list(Bring), [OpenGripper, CloseGripper, Bring, Lift, Reach, MoveObject]);
        let insert = [OpenGripper, CloseGripper, Insert, Bring, Lift, Reach, MoveObject];
        assert_eq!(task_list(Insert), insert);
        assert_eq!(task_list(UnstackStack)[2], UnstackStack);
        assert_eq!(task_list(Reach), [OpenGripper, CloseGripper, Reach, Lift, MoveObject]);
        let expert = [OpenGripper, CloseGripper, UnstackStack, Unstack, Lift, Reach, MoveObject];
        assert_eq!(unstack_stack_expert_tasks(), expert);
    }

    #[test]
    fn main_task_is_index_two_of_its_list() {
        for main in MAIN_TASKS {
            assert_eq!(task_list(main)[2], main);
        }
        assert_eq!(task_list(Task::Stack).len(), 6);
        assert_eq!(task_list(Task::Insert).len(), 7);
        assert_eq!(unstack_stack_expert_tasks()[3], Task::Unstack);
    }
}
