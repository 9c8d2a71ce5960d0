//! Solver processes that never outlive their server. Each OpenFOAM step runs in a process
//! group of its own (so a kill reaches whatever it started) with `PR_SET_PDEATHSIG(SIGKILL)`,
//! so a server that is SIGKILLed or OOM-killed mid-build takes its solver with it instead of
//! leaving minutes of snappyHexMesh or an hour of simpleFoam running. What still escapes (a
//! server killed between fork and the `prctl`) is found by its working directory: every step
//! runs inside its case folder, and [`kill_processes_under`] ends the processes there.

use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command};

/// Starts `cmd` as a solver step: its own process group, killed when the thread that starts it
/// exits. The death signal follows the *thread* that forked (Linux semantics), so the caller
/// waits for the child on the same thread, as [`super::openfoam`]'s steps do.
pub fn spawn_step(cmd: &mut Command) -> std::io::Result<Child> {
    let parent = std::process::id();
    cmd.process_group(0);
    // SAFETY: between fork and exec the closure calls only async-signal-safe functions (prctl,
    // getppid, _exit) and allocates nothing.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong) == -1 {
                return Err(std::io::Error::last_os_error());
            }
            // The server died before the prctl took hold: no signal would ever come.
            if libc::getppid() as u32 != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
    cmd.spawn()
}

/// SIGKILLs the step's whole process group and reaps the step.
pub fn kill_step(child: &mut Child) {
    // The group's id is the leader's pid (process_group(0)).
    if let Ok(pgid) = libc::pid_t::try_from(child.id()) {
        // SAFETY: a plain syscall on a group this process created.
        unsafe {
            libc::kill(-pgid, libc::SIGKILL);
        }
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// The processes (pid, command name) whose working directory lies under `dir`.
pub fn processes_under(dir: &Path) -> Vec<(u32, String)> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .filter_map(|e| {
            let path = e.ok()?.path();
            let pid: u32 = path.file_name()?.to_str()?.parse().ok()?;
            let cwd = std::fs::read_link(path.join("cwd")).ok()?;
            let comm = std::fs::read_to_string(path.join("comm")).ok()?;
            cwd.starts_with(dir).then(|| (pid, comm.trim().to_string()))
        })
        .collect()
}

/// SIGKILLs every process working under `dir` (a dead server's case folder); how many.
pub fn kill_processes_under(dir: &Path) -> usize {
    let found = processes_under(dir);
    for (pid, comm) in &found {
        tracing::warn!(pid, command = %comm, dir = %dir.display(), "killing a solver left by a dead server");
        if let Ok(pid) = libc::pid_t::try_from(*pid) {
            // SAFETY: a plain syscall; the process was identified by its working directory.
            unsafe {
                libc::kill(pid, libc::SIGKILL);
            }
        }
    }
    found.len()
}

/// Whether process `pid` is alive (a zombie is not).
pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        // The state follows the parenthesised command name, which may itself hold spaces.
        stat.rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_dies_with_the_thread_that_started_it() {
        let dir = std::env::temp_dir().join(format!("flightrisk-step-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let d = dir.clone();
        let mut child = std::thread::spawn(move || {
            let mut cmd = Command::new("sleep");
            cmd.arg("600").current_dir(&d);
            // The thread ends without waiting: the death signal kills the step.
            spawn_step(&mut cmd).unwrap()
        })
        .join()
        .unwrap();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        let status = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break status;
            }
            assert!(
                std::time::Instant::now() < deadline,
                "the step outlived its thread"
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(status.signal(), Some(libc::SIGKILL));
        assert!(processes_under(&dir).is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_kill_reaches_the_steps_group() {
        let dir = std::env::temp_dir().join(format!("flightrisk-group-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A shell that starts a grandchild and waits: killing the shell alone would orphan it.
        let mut cmd = Command::new("sh");
        cmd.arg("-c").arg("sleep 600 & wait").current_dir(&dir);
        let mut child = spawn_step(&mut cmd).unwrap();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        while processes_under(&dir).len() < 2 {
            assert!(std::time::Instant::now() < deadline, "no grandchild");
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        kill_step(&mut child);
        while !processes_under(&dir).iter().all(|(pid, _)| !alive(*pid)) {
            assert!(
                std::time::Instant::now() < deadline,
                "{:?}",
                processes_under(&dir)
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
