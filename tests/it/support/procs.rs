//! Real child processes of the built binaries, with their output read line
//! by line (to wait on what they print) and killed when dropped.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

pub struct Proc {
    pub name: String,
    child: Child,
    /// The child's standard input, when it reads commands.
    stdin: Option<std::process::ChildStdin>,
    lines: tokio::sync::mpsc::UnboundedReceiver<String>,
    log: Arc<Mutex<Vec<String>>>,
}

impl Proc {
    /// Starts `bin` (a workspace binary) with `args`; `RUST_LOG` defaults to
    /// `info` so the tests can wait on log lines.
    pub fn spawn(name: &str, bin: &str, args: &[String]) -> Proc {
        Proc::spawn_path(name, &super::bin(bin), args)
    }

    /// Starts the program at `path`.
    pub fn spawn_path(name: &str, path: &std::path::Path, args: &[String]) -> Proc {
        Proc::spawn_command(name, Command::new(path).args(args), false)
    }

    /// Starts `command`, its standard input a pipe when `stdin` (see
    /// [`Proc::send_line`]).
    pub fn spawn_command(name: &str, command: &mut Command, stdin: bool) -> Proc {
        let mut child = command
            .env(
                "RUST_LOG",
                std::env::var("HAPTIC_TEST_LOG").unwrap_or_else(|_| "info".into()),
            )
            .stdin(if stdin { Stdio::piped() } else { Stdio::null() })
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name}: {e}"));
        let stdin = child.stdin.take();
        let (tx, lines) = tokio::sync::mpsc::unbounded_channel();
        let log = Arc::new(Mutex::new(Vec::new()));
        let out = child.stdout.take().unwrap();
        let err = child.stderr.take().unwrap();
        for stream in [
            Box::new(out) as Box<dyn std::io::Read + Send>,
            Box::new(err),
        ] {
            let tx = tx.clone();
            let log = log.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(stream).lines().map_while(Result::ok) {
                    log.lock().unwrap().push(line.clone());
                    let _ = tx.send(line);
                }
            });
        }
        Proc {
            name: name.to_owned(),
            child,
            stdin,
            lines,
            log,
        }
    }

    /// Writes a line to the child's standard input.
    pub fn send_line(&mut self, line: &str) {
        use std::io::Write;
        let stdin = self.stdin.as_mut().expect("started with stdin");
        writeln!(stdin, "{line}").unwrap();
        stdin.flush().unwrap();
    }

    /// The next output line `pick` accepts, within `within`.
    pub async fn wait_line(&mut self, within: Duration, pick: impl Fn(&str) -> bool) -> String {
        let deadline = tokio::time::Instant::now() + within;
        loop {
            match tokio::time::timeout_at(deadline, self.lines.recv()).await {
                Ok(Some(l)) if pick(&l) => return l,
                Ok(Some(_)) => {}
                _ => panic!(
                    "{}: the awaited line did not come within {within:?}; output:\n{}",
                    self.name,
                    self.tail()
                ),
            }
        }
    }

    /// A checking script's verdicts: one JSON line
    /// `{"check": ..., "ok": ..., "detail": ...}` per check until
    /// `{"check": "done"}`, each within `within`; asserts there are `count`
    /// and every one is ok.
    pub async fn checks(&mut self, within: Duration, count: usize) {
        let mut checks = Vec::new();
        loop {
            let line = self.wait_line(within, |l| l.starts_with('{')).await;
            let v: serde_json::Value = serde_json::from_str(&line).unwrap();
            eprintln!("{}: {v}", self.name);
            if v["check"] == "done" {
                break;
            }
            checks.push(v);
        }
        assert_eq!(checks.len(), count, "{checks:#?}");
        for c in &checks {
            assert_eq!(c["ok"], true, "{c}");
        }
    }

    /// The last lines of output, for failure messages.
    pub fn tail(&self) -> String {
        let log = self.log.lock().unwrap();
        let from = log.len().saturating_sub(40);
        log[from..].join("\n")
    }

    /// SIGKILL: no goodbye, no flush, sockets closed by the kernel.
    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Sends a signal by name (`STOP`, `CONT`, ...) with `kill`.
    pub fn signal(&self, name: &str) {
        let ok = Command::new("kill")
            .args([&format!("-{name}"), &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success(), "kill -{name} {}", self.child.id());
    }

    /// SIGINT, as Ctrl-C, and the exit status within `within`.
    pub fn interrupt(&mut self, within: Duration) -> ExitStatus {
        let ok = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success(), "kill -INT {}", self.child.id());
        let deadline = Instant::now() + within;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            assert!(
                Instant::now() < deadline,
                "{} did not stop within {within:?} of SIGINT; output:\n{}",
                self.name,
                self.tail()
            );
            // Polling the exit status (no notification exists for it).
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        if std::thread::panicking() {
            eprintln!("--- {} output (last lines):\n{}", self.name, self.tail());
        }
    }
}

/// Runs a program to its end (bounded, off the async workers), which must
/// succeed (its stderr is the failure's message).
pub async fn run_to_end(program: std::path::PathBuf, args: Vec<String>) -> std::process::Output {
    let run = tokio::task::spawn_blocking(move || {
        std::process::Command::new(program)
            .args(&args)
            .output()
            .unwrap()
    });
    let out = tokio::time::timeout(std::time::Duration::from_secs(120), run)
        .await
        .expect("did not finish")
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}
