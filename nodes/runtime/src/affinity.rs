//! Pinning an actor to one CPU.
//!
//! A lockstep actor (simulator + policy node, and the DDS threads between them) is a strict
//! relay: at any moment one of its threads works and the others wait for it. Spread over
//! several CPUs, every hand-off wakes an idle CPU, which on a virtual machine costs tens of
//! microseconds and can double the step time; on one CPU the woken thread simply runs next.
//! `lfgp launch` (processes mode) and `lfgp bench loop` therefore pin each actor to a CPU of its
//! own, as `taskset -c N` would.

use std::io;

/// The CPUs this process may run on (its affinity mask), in increasing order.
pub fn allowed_cpus() -> io::Result<Vec<usize>> {
    // SAFETY: cpu_set_t is plain data; sched_getaffinity writes at most size_of::<cpu_set_t>() bytes.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Err(io::Error::last_os_error());
        }
        Ok((0..libc::CPU_SETSIZE as usize).filter(|&cpu| libc::CPU_ISSET(cpu, &set)).collect())
    }
}

/// Restricts the calling thread, and every thread or process it starts afterwards, to `cpu`.
pub fn pin_current_thread(cpu: usize) -> io::Result<()> {
    set_affinity(cpu)
}

/// Makes `command`'s process start pinned to `cpu` (its threads inherit the mask).
pub fn pin_command(command: &mut std::process::Command, cpu: usize) {
    use std::os::unix::process::CommandExt as _;
    // SAFETY: the closure runs between fork and exec and only makes one system call
    // (sched_setaffinity is async-signal-safe); it allocates nothing.
    unsafe {
        command.pre_exec(move || set_affinity(cpu));
    }
}

fn set_affinity(cpu: usize) -> io::Result<()> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(io::Error::new(io::ErrorKind::InvalidInput, "CPU index out of range"));
    }
    // SAFETY: cpu_set_t is plain data and cpu is below CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(io::Error::last_os_error());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pinned_thread_and_its_children_run_on_that_cpu_only() {
        let cpus = allowed_cpus().unwrap();
        assert!(!cpus.is_empty());
        let cpu = *cpus.last().unwrap();
        // On a thread of its own, so the test harness's other threads keep their mask.
        std::thread::spawn(move || {
            pin_current_thread(cpu).unwrap();
            assert_eq!(allowed_cpus().unwrap(), [cpu]);
            let child = std::thread::spawn(allowed_cpus).join().unwrap().unwrap();
            assert_eq!(child, [cpu]);
        })
        .join()
        .unwrap();
        assert_eq!(allowed_cpus().unwrap(), cpus, "the pin must not leak to other threads");
    }

    #[test]
    fn a_pinned_command_starts_on_that_cpu() {
        let cpu = *allowed_cpus().unwrap().first().unwrap();
        let mut command = std::process::Command::new("sh");
        command.args(["-c", "grep Cpus_allowed_list /proc/self/status"]);
        pin_command(&mut command, cpu);
        let out = command.output().unwrap();
        assert!(out.status.success());
        let text = String::from_utf8(out.stdout).unwrap();
        assert_eq!(text.split_whitespace().last(), Some(cpu.to_string().as_str()), "{text}");
    }

    #[test]
    fn an_impossible_cpu_is_an_error() {
        std::thread::spawn(|| assert!(pin_current_thread(1 << 20).is_err())).join().unwrap();
        let mut command = std::process::Command::new("true");
        pin_command(&mut command, 1 << 20);
        assert!(command.status().is_err());
    }
}
