//! A detector's child process: started in its own process group (killed with the harness on
//! Linux), its pipes read and written against a deadline, its standard error's tail kept for
//! messages, and stopped by closing its input, then killed if it does not exit.

use std::collections::VecDeque;
use std::io::{self, ErrorKind, Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::process::{Child, ChildStdin, ChildStdout, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How much of the detector's standard error is kept for messages (bytes).
const STDERR_TAIL_BYTES: usize = 4096;
/// How long a detector has to exit after its input closes before its group is killed.
pub const EXIT_GRACE: Duration = Duration::from_secs(2);
/// The pipe size asked for (Linux allows 1 MiB unprivileged): a KITTI image (466 KB) then
/// crosses in one write instead of eight 64 KiB rounds.
const PIPE_BYTES: i32 = 1 << 20;

/// Why a read or write on the detector's pipes stopped.
#[derive(Debug)]
pub enum PipeError {
    /// The deadline passed.
    TimedOut,
    /// The detector closed the pipe (it exited, or closed its output).
    Closed,
    /// Another I/O error.
    Io(io::Error),
}

/// A running detector process.
pub struct DetectorProcess {
    child: Child,
    stdin: Option<ChildStdin>,
    stdout: ChildStdout,
    stderr_tail: Arc<Mutex<VecDeque<u8>>>,
    /// The thread that started it: on Linux the child dies with that thread
    /// (`PR_SET_PDEATHSIG` follows the creating thread, not the process).
    pub started_by: std::thread::ThreadId,
}

fn set_nonblocking_and_large(fd: i32) -> io::Result<()> {
    // SAFETY: fcntl on a pipe descriptor this process owns; no memory is passed.
    unsafe {
        let flags = libc::fcntl(fd, libc::F_GETFL);
        if flags < 0 || libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK) < 0 {
            return Err(io::Error::last_os_error());
        }
        #[cfg(target_os = "linux")]
        libc::fcntl(fd, libc::F_SETPIPE_SZ, PIPE_BYTES); // best effort: a small pipe works too
    }
    Ok(())
}

/// Waits until `fd` is ready for `events` or the deadline passes.
fn wait_ready(fd: i32, events: i16, deadline: Instant) -> Result<(), PipeError> {
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(PipeError::TimedOut);
        }
        let mut p = libc::pollfd {
            fd,
            events,
            revents: 0,
        };
        let ms = left.as_millis().clamp(1, i32::MAX as u128) as i32;
        // SAFETY: one valid pollfd for the duration of the call.
        let n = unsafe { libc::poll(&mut p, 1, ms) };
        if n > 0 {
            return Ok(());
        }
        if n < 0 {
            let e = io::Error::last_os_error();
            if e.kind() != ErrorKind::Interrupted {
                return Err(PipeError::Io(e));
            }
        }
    }
}

impl DetectorProcess {
    /// Starts `command` (program and arguments, no shell) with piped input and output.
    pub fn spawn(command: &[String]) -> io::Result<Self> {
        let (program, args) = command
            .split_first()
            .ok_or_else(|| io::Error::new(ErrorKind::InvalidInput, "the command is empty"))?;
        let mut cmd = Command::new(program);
        cmd.args(args)
            .env("VOBENCH_DETECTOR_PROTOCOL", "1")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .process_group(0);
        #[cfg(target_os = "linux")]
        // SAFETY: prctl is async-signal-safe; nothing is allocated between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(io::Error::last_os_error());
                }
                // The harness may have died between fork and prctl: then nothing would kill us.
                if libc::getppid() == 1 {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
        let mut child = cmd.spawn()?;
        let (stdin, stdout, stderr) =
            match (child.stdin.take(), child.stdout.take(), child.stderr.take()) {
                (Some(i), Some(o), Some(e)) => (i, o, e),
                _ => return Err(io::Error::other("the child's pipes were not created")),
            };
        set_nonblocking_and_large(stdin.as_raw_fd())?;
        set_nonblocking_and_large(stdout.as_raw_fd())?;
        let stderr_tail = Arc::new(Mutex::new(VecDeque::new()));
        let tail = stderr_tail.clone();
        // Drains standard error so a chatty detector never blocks on it; ends at its EOF.
        std::thread::Builder::new()
            .name("detector-stderr".into())
            .spawn(move || {
                let mut stderr = stderr;
                let mut buf = [0u8; 4096];
                while let Ok(n) = stderr.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    let mut t = tail.lock().unwrap_or_else(|p| p.into_inner());
                    t.extend(&buf[..n]);
                    let excess = t.len().saturating_sub(STDERR_TAIL_BYTES);
                    t.drain(..excess);
                }
            })?;
        Ok(Self {
            child,
            stdin: Some(stdin),
            stdout,
            stderr_tail,
            started_by: std::thread::current().id(),
        })
    }

    /// The child's process id.
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// Writes every buffer, in order, by the deadline. A detector that died gives
    /// [`PipeError::Closed`], never a SIGPIPE (see [`without_sigpipe`]).
    pub fn write_all_by(&mut self, bufs: &[&[u8]], deadline: Instant) -> Result<(), PipeError> {
        without_sigpipe(|| self.write_all_unguarded(bufs, deadline))
    }

    fn write_all_unguarded(&mut self, bufs: &[&[u8]], deadline: Instant) -> Result<(), PipeError> {
        let stdin = self.stdin.as_mut().ok_or(PipeError::Closed)?;
        let fd = stdin.as_raw_fd();
        for buf in bufs {
            let mut done = 0;
            while done < buf.len() {
                match stdin.write(&buf[done..]) {
                    Ok(0) => return Err(PipeError::Closed),
                    Ok(n) => done += n,
                    Err(e) if e.kind() == ErrorKind::WouldBlock => {
                        wait_ready(fd, libc::POLLOUT, deadline)?
                    }
                    Err(e) if e.kind() == ErrorKind::Interrupted => {}
                    Err(e) if e.kind() == ErrorKind::BrokenPipe => return Err(PipeError::Closed),
                    Err(e) => return Err(PipeError::Io(e)),
                }
            }
        }
        Ok(())
    }

    /// Fills `buf` by the deadline.
    pub fn read_exact_by(&mut self, buf: &mut [u8], deadline: Instant) -> Result<(), PipeError> {
        let fd = self.stdout.as_raw_fd();
        let mut done = 0;
        while done < buf.len() {
            match self.stdout.read(&mut buf[done..]) {
                Ok(0) => return Err(PipeError::Closed),
                Ok(n) => done += n,
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    wait_ready(fd, libc::POLLIN, deadline)?
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(PipeError::Io(e)),
            }
        }
        Ok(())
    }

    /// Reads one line (without its `\n`) of at most `max` bytes by the deadline, a byte at a
    /// time so that nothing after the line is consumed.
    pub fn read_line_by(&mut self, max: usize, deadline: Instant) -> Result<Vec<u8>, PipeError> {
        let mut line = Vec::new();
        let mut byte = [0u8; 1];
        loop {
            self.read_exact_by(&mut byte, deadline)?;
            if byte[0] == b'\n' {
                return Ok(line);
            }
            line.push(byte[0]);
            if line.len() > max {
                return Err(PipeError::Io(io::Error::new(
                    ErrorKind::InvalidData,
                    format!("no end of line in the first {max} bytes"),
                )));
            }
        }
    }

    /// Its last standard error, as text ("" when it wrote none).
    pub fn stderr_tail(&self) -> String {
        let t = self.stderr_tail.lock().unwrap_or_else(|p| p.into_inner());
        let bytes: Vec<u8> = t.iter().copied().collect();
        String::from_utf8_lossy(&bytes).trim_end().to_string()
    }

    /// How it ended, waiting up to `grace` for it to; `None` while it still runs.
    pub fn exit_status_within(&mut self, grace: Duration) -> Option<ExitStatus> {
        let until = Instant::now() + grace;
        loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status);
            }
            if Instant::now() >= until {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Kills its whole process group now and reaps it.
    pub fn kill(&mut self) {
        self.stdin = None;
        kill_group(self.child.id());
        let _ = self.child.wait();
    }
}

/// Runs `f` with SIGPIPE blocked in this thread, so that a write to a detector that died fails
/// with EPIPE instead of killing the process: `vobench` restores SIGPIPE's default action
/// (so that `vobench … | head` ends quietly), and a pipe write raises SIGPIPE in the writing
/// thread. A SIGPIPE the write left pending is taken off before the mask is restored; one that
/// was pending before is left alone.
fn without_sigpipe<T>(f: impl FnOnce() -> T) -> T {
    // SAFETY: signal-set calls on local sigset_t values; the mask is this thread's and is
    // restored before returning; sigtimedwait with a zero timeout only dequeues.
    unsafe {
        let mut pipe: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut pipe);
        libc::sigaddset(&mut pipe, libc::SIGPIPE);
        let pending_now = || {
            let mut pending: libc::sigset_t = std::mem::zeroed();
            libc::sigpending(&mut pending);
            libc::sigismember(&pending, libc::SIGPIPE) == 1
        };
        let was_pending = pending_now();
        let mut old: libc::sigset_t = std::mem::zeroed();
        libc::pthread_sigmask(libc::SIG_BLOCK, &pipe, &mut old);
        let out = f();
        if !was_pending && pending_now() {
            let zero = libc::timespec {
                tv_sec: 0,
                tv_nsec: 0,
            };
            libc::sigtimedwait(&pipe, std::ptr::null_mut(), &zero);
        }
        libc::pthread_sigmask(libc::SIG_SETMASK, &old, std::ptr::null_mut());
        out
    }
}

/// SIGKILL to the process group led by `pid` (a reaped leader's group may still hold
/// grandchildren; a group with nobody left gives ESRCH, which is fine).
fn kill_group(pid: u32) {
    // SAFETY: a signal to a process group this process created; no memory involved.
    unsafe {
        libc::killpg(pid as i32, libc::SIGKILL);
    }
}

/// An exit status as a message says it.
pub fn describe_exit(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exited with status {code}"),
        (None, Some(signal)) => format!("was killed by signal {signal}"),
        _ => format!("ended ({status})"),
    }
}

impl Drop for DetectorProcess {
    /// Closes its input (the protocol's request to exit), waits [`EXIT_GRACE`] for it, then
    /// kills its group: nothing it started outlives it.
    fn drop(&mut self) {
        self.stdin = None;
        let pid = self.child.id();
        let until = Instant::now() + EXIT_GRACE;
        loop {
            // WNOWAIT: the leader stays a zombie, so its group id is not reused before the
            // group is killed below.
            let mut info: libc::siginfo_t = unsafe { std::mem::zeroed() };
            // SAFETY: waitid on our own child with a valid siginfo buffer.
            let r = unsafe {
                libc::waitid(
                    libc::P_PID,
                    pid as libc::id_t,
                    &mut info,
                    libc::WEXITED | libc::WNOHANG | libc::WNOWAIT,
                )
            };
            // SAFETY: si_pid is set by waitid when a child changed state (0 otherwise).
            if r != 0 || unsafe { info.si_pid() } != 0 || Instant::now() >= until {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        kill_group(pid);
        let _ = self.child.wait();
    }
}
