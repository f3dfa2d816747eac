//! External detectors: a program that speaks the detector protocol
//! (`docs/external-detectors.md`) as a [`crate::FeatureExtractor`]'s engine. The process is
//! started once per thread and detector and kept for every later job of that thread
//! ([`checkout`] / [`checkin`]); one that faulted is dropped, which kills it.

mod process;
pub mod wire;

use std::cell::RefCell;
use std::sync::Arc;
use std::time::{Duration, Instant};

use vo_config::{ExternalDescriptor, ExternalDetector, ExternalId};
use vo_dataset::GrayImage;

use crate::{Descriptors, Keypoint, VisionError};
use process::{describe_exit, DetectorProcess, PipeError};
use wire::{ReplyStatus, REPLY_COUNTS_BYTES, REPLY_PREFIX_BYTES};

/// One image's answer from an external detector.
#[derive(Debug, Clone)]
pub struct ExternalReply {
    /// The keypoints, checked to lie in the image.
    pub keypoints: Vec<Keypoint>,
    /// Their descriptors, one row each.
    pub descriptors: Descriptors,
    /// The detector's own time for the image, as it reported it (ms).
    pub detector_ms: f64,
}

/// A started external detector that has passed its handshake.
pub struct ExternalDetectorProcess {
    id: ExternalId,
    spec: Arc<ExternalDetector>,
    descriptor: ExternalDescriptor,
    process: DetectorProcess,
    sequence: u32,
}

impl ExternalDetectorProcess {
    /// Starts the detector's command and checks its handshake against the config.
    pub fn start(id: ExternalId) -> Result<Self, VisionError> {
        let spec = id.spec();
        let fail = |problem: String| external_error(&spec, "its start", problem);
        if spec.command.is_empty() {
            return Err(fail(
                "no command is known for it: give one in the config (\"command\": [...]) or with --detector-command"
                    .to_string(),
            ));
        }
        let mut process = DetectorProcess::spawn(&spec.command)
            .map_err(|e| fail(format!("cannot start {:?}: {e}", spec.command[0])))?;
        let deadline = Instant::now() + Duration::from_millis(spec.startup_timeout_ms);
        let line = match process.read_line_by(wire::MAX_HANDSHAKE_BYTES, deadline) {
            Ok(line) => line,
            Err(e) => {
                let problem =
                    pipe_problem(&mut process, e, spec.startup_timeout_ms, "its handshake");
                return Err(fail(problem));
            }
        };
        let handshake = wire::parse_handshake(&line).map_err(fail)?;
        if handshake.name != spec.name {
            return Err(fail(format!(
                "its handshake names it {:?}; the config names it {:?}",
                handshake.name, spec.name
            )));
        }
        if let Some(stated) = spec.descriptor {
            let d = handshake.descriptor;
            if (stated.kind, stated.length, stated.norm()) != (d.kind, d.length, d.norm()) {
                return Err(fail(format!(
                    "its handshake declares descriptors of {}; the config states {}",
                    handshake.descriptor, stated
                )));
            }
        }
        id.learn_descriptor(handshake.descriptor);
        Ok(Self {
            id,
            spec,
            descriptor: handshake.descriptor,
            process,
            sequence: 0,
        })
    }

    /// The detector's index.
    pub fn id(&self) -> ExternalId {
        self.id
    }

    /// The child's process id (for tests that check it is gone).
    pub fn pid(&self) -> u32 {
        self.process.id()
    }

    /// The descriptor its handshake declared.
    pub fn descriptor(&self) -> ExternalDescriptor {
        self.descriptor
    }

    /// Sends one gray image and reads and checks the reply. After an error the process is in
    /// an unknown state: drop it (which kills it).
    pub fn detect(&mut self, image: &GrayImage) -> Result<ExternalReply, VisionError> {
        let sequence = self.sequence;
        self.sequence = self.sequence.wrapping_add(1);
        self.exchange(image, sequence).map_err(|problem| {
            let what = format!("image {sequence} ({}×{} gray)", image.width, image.height);
            external_error(&self.spec, &what, problem)
        })
    }

    /// One request and its checked reply; the error is what was wrong.
    fn exchange(&mut self, image: &GrayImage, sequence: u32) -> Result<ExternalReply, String> {
        let deadline = Instant::now() + Duration::from_millis(self.spec.timeout_ms);
        let header = wire::request_header(sequence, image.width, image.height, 1);
        if let Err(e) = self.process.write_all_by(&[&header, &image.data], deadline) {
            return Err(self.pipe_problem(e, "the image"));
        }
        let mut prefix = [0u8; REPLY_PREFIX_BYTES];
        self.read(&mut prefix, deadline, "a reply")?;
        if wire::parse_reply_prefix(&prefix, sequence)? == ReplyStatus::Failed {
            let message = self.read_message(deadline).unwrap_or_else(|p| p);
            return Err(format!("the detector failed: {message}"));
        }
        let mut counts = [0u8; REPLY_COUNTS_BYTES];
        self.read(&mut counts, deadline, "a reply")?;
        let counts = wire::parse_reply_counts(&counts, &self.descriptor)?;
        let mut kp_bytes = vec![0u8; counts.keypoint_bytes()];
        self.read(&mut kp_bytes, deadline, "a reply's keypoints")?;
        let mut desc_bytes = vec![0u8; counts.descriptor_bytes(&self.descriptor)];
        self.read(&mut desc_bytes, deadline, "a reply's descriptors")?;
        let n = counts.keypoints as usize;
        Ok(ExternalReply {
            keypoints: wire::decode_keypoints(&kp_bytes, n, image.width, image.height)?,
            descriptors: wire::decode_descriptors(desc_bytes, n, &self.descriptor)?,
            detector_ms: counts.detector_ms,
        })
    }

    /// Fills `buf` from the detector by the deadline, or says what went wrong.
    fn read(&mut self, buf: &mut [u8], deadline: Instant, waiting_for: &str) -> Result<(), String> {
        self.process
            .read_exact_by(buf, deadline)
            .map_err(|e| self.pipe_problem(e, waiting_for))
    }

    fn pipe_problem(&mut self, e: PipeError, waiting_for: &str) -> String {
        pipe_problem(&mut self.process, e, self.spec.timeout_ms, waiting_for)
    }

    fn read_message(&mut self, deadline: Instant) -> Result<String, String> {
        let mut len = [0u8; 4];
        self.process
            .read_exact_by(&mut len, deadline)
            .map_err(|_| "(its message could not be read)".to_string())?;
        let len = u32::from_le_bytes(len).min(wire::MAX_MESSAGE_BYTES) as usize;
        let mut text = vec![0u8; len];
        self.process
            .read_exact_by(&mut text, deadline)
            .map_err(|_| "(its message could not be read)".to_string())?;
        Ok(String::from_utf8_lossy(&text).into_owned())
    }
}

/// What went wrong on a pipe, with the process's end and its last standard error when it
/// ended; a detector that timed out is killed here.
fn pipe_problem(
    process: &mut DetectorProcess,
    e: PipeError,
    timeout_ms: u64,
    waiting_for: &str,
) -> String {
    let problem = match e {
        PipeError::TimedOut => {
            process.kill();
            format!("no {waiting_for} within {timeout_ms} ms (the detector was killed)")
        }
        PipeError::Closed => match process.exit_status_within(Duration::from_millis(500)) {
            Some(status) => format!(
                "the detector {} while vobench waited for {waiting_for}",
                describe_exit(status)
            ),
            None => format!("the detector closed its pipe while vobench waited for {waiting_for}"),
        },
        PipeError::Io(e) => format!("{e} while vobench waited for {waiting_for}"),
    };
    let tail = process.stderr_tail();
    if tail.is_empty() {
        problem
    } else {
        format!("{problem}; its last standard error:\n{tail}")
    }
}

fn external_error(spec: &ExternalDetector, image: &str, problem: String) -> VisionError {
    VisionError::External {
        detector: format!("{}{}", vo_config::EXTERNAL_PREFIX, spec.name),
        command: spec.command_line(),
        image: image.to_string(),
        problem,
    }
}

thread_local! {
    /// The external detectors this thread started and is not using: kept for its next job.
    static IDLE: RefCell<Vec<ExternalDetectorProcess>> = const { RefCell::new(Vec::new()) };
}

/// An idle process of detector `id` this thread started, or a new one.
pub fn checkout(id: ExternalId) -> Result<ExternalDetectorProcess, VisionError> {
    let idle = IDLE.with(|idle| {
        let mut idle = idle.borrow_mut();
        idle.iter()
            .position(|p| p.id == id)
            .map(|i| idle.swap_remove(i))
    });
    match idle {
        Some(p) => Ok(p),
        None => ExternalDetectorProcess::start(id),
    }
}

/// Keeps a healthy process for this thread's next job. One another thread started is dropped
/// instead (stopping it): on Linux it would die with its starting thread anyway.
pub fn checkin(process: ExternalDetectorProcess) {
    if process.process.started_by == std::thread::current().id() {
        // During thread teardown the slot may be gone; then the process is simply dropped.
        let _ = IDLE.try_with(|idle| idle.borrow_mut().push(process));
    }
}

/// Stops every idle external detector of this thread (they also stop when it ends).
pub fn stop_idle() {
    let idle = IDLE.with(|idle| std::mem::take(&mut *idle.borrow_mut()));
    drop(idle);
}
