//! Child processes that are stopped by their PID, also when the code that
//! started them fails: SIGTERM, a grace period, then SIGKILL. Used by the
//! demo, the tests and the benchmarks, which start nodes as processes.

use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// A process of ours, stopped by PID on drop.
pub struct Proc {
    child: Child,
    name: String,
}

impl Proc {
    /// Guards a child already spawned; `name` is for the log lines.
    pub fn new(child: Child, name: impl Into<String>) -> Proc {
        Proc {
            child,
            name: name.into(),
        }
    }

    /// Spawns `cmd` and guards it.
    pub fn spawn(cmd: &mut Command, name: &str) -> std::io::Result<Proc> {
        Ok(Proc::new(cmd.spawn()?, name))
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The child itself, e.g. to take its stdio pipes or `try_wait` it.
    pub fn child_mut(&mut self) -> &mut Child {
        &mut self.child
    }

    /// The exit code once it exits by itself within `limit`; else stops it.
    pub fn wait_or_stop(&mut self, limit: Duration) -> Option<i32> {
        let deadline = Instant::now() + limit;
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.child.try_wait() {
                return status.code();
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        eprintln!("{}: still running after {limit:?}", self.name);
        self.stop()
    }

    /// SIGTERM by PID, up to 5 s for it to exit, then SIGKILL. The exit
    /// code, or `None` when a signal ended it.
    pub fn stop(&mut self) -> Option<i32> {
        if let Ok(Some(status)) = self.child.try_wait() {
            return status.code();
        }
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.child.try_wait() {
                return status.code();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        eprintln!("{}: no exit after SIGTERM, killing", self.name);
        let _ = self.child.kill();
        self.child.wait().ok().and_then(|s| s.code())
    }

    /// SIGKILL by PID (a crash: no clean-up in the child), then waits for it.
    /// A child that has already exited is only reaped, never signalled.
    pub fn kill9(&mut self) -> std::io::Result<ExitStatus> {
        if let Ok(Some(status)) = self.child.try_wait() {
            return Ok(status);
        }
        let _ = self.child.kill();
        self.child.wait()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dropped_guard_stops_its_child() {
        let mut p = Proc::spawn(Command::new("sleep").arg("30"), "sleep").unwrap();
        let pid = p.pid();
        assert!(p.child_mut().try_wait().unwrap().is_none());
        drop(p);
        // The PID is gone (reaped): /proc has no such process any more.
        assert!(!std::path::Path::new(&format!("/proc/{pid}")).exists());
        let mut q = Proc::spawn(Command::new("sleep").arg("30"), "sleep").unwrap();
        assert!(!q.kill9().unwrap().success());
        assert_eq!(q.wait_or_stop(Duration::from_millis(10)), None);
    }
}
