"""External detectors in Python: the detector side of the ``vobench-detector`` protocol.

A detector is a function ``detect(image) -> (keypoints, descriptors)``; :func:`serve` does the
rest (``docs/external-detectors.md``)::

    import numpy as np
    from vobench.detector import serve

    def detect(image: np.ndarray):
        ...                       # image: uint8, H x W (gray) or H x W x 3 (BGR)
        return keypoints, descriptors

    serve(detect, name="mine", descriptor=("binary", 32))

and vobench runs it with ``vobench run --detector external:mine --detector-command
"python3 mine.py"``.

Wire format (all little-endian, no padding):

- handshake: one JSON line ``{"protocol": "vobench-detector", "version": 1, "name": ...,
  "descriptor": {"kind": ..., "length": ..., "norm": ...}}``;
- request: ``VBIM``, u32 sequence, u32 width, u32 height, u32 channels, then the pixels;
- reply: ``VBKP``, u32 sequence, u32 status, u32 N, u32 L, f64 detector ms, N x (f32 x, f32 y,
  f32 size, f32 angle, f32 response, i32 octave), then N x L bytes (binary) or N x L float32
  (float); status 1: ``VBKP``, u32 sequence, u32 1, u32 byte count, UTF-8 message.
"""

from __future__ import annotations

import ctypes
import json
import itertools
import math
import operator
import os
import re
import signal
import struct
import sys
import time
import traceback
from dataclasses import dataclass
from typing import (
    Any,
    BinaryIO,
    Callable,
    List,
    Mapping,
    Optional,
    Sequence,
    Tuple,
    Union,
)

import numpy as np

from ._errors import VobenchError

__all__ = [
    "serve",
    "DetectFn",
    "DescriptorSpec",
    "ProtocolError",
    "PROTOCOL",
    "VERSION",
    "DEFAULT_SIZE",
    "DEFAULT_ANGLE",
    "DEFAULT_RESPONSE",
    "DEFAULT_OCTAVE",
    "MAX_KEYPOINTS",
    "handshake_line",
    "encode_request",
    "decode_request",
    "encode_reply",
    "encode_failure",
    "decode_reply",
    "Reply",
    "keypoints_array",
]

PROTOCOL = "vobench-detector"
VERSION = 1
REQUEST_MAGIC = b"VBIM"
REPLY_MAGIC = b"VBKP"
MAX_KEYPOINTS = 1_000_000
MAX_DESCRIPTOR_LENGTH = 4096
# A failure message longer than this is cut (at a UTF-8 boundary): the harness quotes it.
MAX_MESSAGE_BYTES = 16 * 1024

# Keypoint defaults for what a detector does not give. Size 7 px is the diameter of the FAST
# Bresenham circle of radius 3 (cv::FastFeatureDetector reports size 7, as do ORB's FAST
# keypoints at level 0 relative to its 31 px patch): the repeatability's regions (radius
# size/2) and the descriptors' patches then match what vobench's own FAST/GFTT keypoints carry.
DEFAULT_SIZE = 7.0
DEFAULT_ANGLE = -1.0  # OpenCV's "no orientation"
DEFAULT_RESPONSE = 0.0
DEFAULT_OCTAVE = 0

_REQUEST_HEADER = struct.Struct("<4sIIII")  # 20 bytes
_REPLY_HEADER = struct.Struct("<4sIIIId")  # 28 bytes
_FAILURE_HEADER = struct.Struct("<4sIII")  # magic, sequence, status 1, byte count
_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,40}$")

DescriptorSpec = Union[Tuple[str, int], Mapping[str, Any]]
"""``("binary", 32)``, ``("float", 256)``, or ``{"kind": ..., "length": ...}``."""

DetectFn = Callable[[np.ndarray], Tuple[Any, Any]]
"""``detect(image) -> (keypoints, descriptors)``."""


class ProtocolError(VobenchError):
    """The stream from the harness is not the protocol (wrong magic, bad header)."""


# --------------------------------------------------------------------------------------------
# Handshake


def _descriptor(descriptor: DescriptorSpec) -> Tuple[str, int]:
    if isinstance(descriptor, Mapping):
        kind, length = descriptor.get("kind"), descriptor.get("length")
    else:
        try:
            kind, length = descriptor
        except (TypeError, ValueError):
            raise ValueError(
                f"descriptor must be (kind, length) or {{'kind': ..., 'length': ...}}, got {descriptor!r}"
            ) from None
    if kind not in ("binary", "float"):
        raise ValueError(f"descriptor kind must be 'binary' or 'float', got {kind!r}")
    if isinstance(length, bool) or not isinstance(length, (int, np.integer)):
        raise ValueError(f"descriptor length must be an integer, got {length!r}")
    if not 1 <= int(length) <= MAX_DESCRIPTOR_LENGTH:
        raise ValueError(f"descriptor length must be 1-{MAX_DESCRIPTOR_LENGTH}, got {length}")
    return str(kind), int(length)


def handshake_line(name: str, descriptor: DescriptorSpec = ("float", 256)) -> bytes:
    """The handshake the detector writes first: one JSON line, ``\\n``-terminated, UTF-8."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(
            f"detector name {name!r}: letters, digits, '-', '_', '.', 1-40 characters"
        )
    kind, length = _descriptor(descriptor)
    message = {
        "protocol": PROTOCOL,
        "version": VERSION,
        "name": name,
        "descriptor": {
            "kind": kind,
            "length": length,
            "norm": "hamming" if kind == "binary" else "l2",
        },
    }
    return (json.dumps(message) + "\n").encode("utf-8")


# --------------------------------------------------------------------------------------------
# Requests


def encode_request(sequence: int, image: np.ndarray) -> bytes:
    """A request as the harness sends it (for tests and fake harnesses)."""
    image = np.ascontiguousarray(image, dtype=np.uint8)
    if image.ndim == 2:
        channels = 1
    elif image.ndim == 3 and image.shape[2] in (1, 3):
        channels = image.shape[2]
    else:
        raise ValueError(f"image must be HxW or HxWx3 uint8, got shape {image.shape}")
    h, w = image.shape[:2]
    return _REQUEST_HEADER.pack(REQUEST_MAGIC, sequence, w, h, channels) + image.tobytes()


def _read_exact_into(stream: BinaryIO, view: memoryview) -> int:
    """Fill ``view`` from ``stream``; returns the bytes read (less than its size at EOF)."""
    got = 0
    n = len(view)
    while got < n:
        k = stream.readinto(view[got:])  # type: ignore[attr-defined]
        if not k:
            break
        got += k
    return got


def decode_request(stream: BinaryIO) -> Optional[Tuple[int, np.ndarray]]:
    """Read one request: ``(sequence, image)``, or ``None`` at end of input.

    Raises:
        ProtocolError: wrong magic, channels other than 1 or 3, or input ending inside a request.
    """
    header = bytearray(_REQUEST_HEADER.size)
    got = _read_exact_into(stream, memoryview(header))
    if got == 0:
        return None
    if got < len(header):
        raise ProtocolError(f"input ended inside a request header ({got} of 20 bytes)")
    magic, sequence, width, height, channels = _REQUEST_HEADER.unpack(header)
    if magic != REQUEST_MAGIC:
        raise ProtocolError(
            f"request magic {bytes(magic)!r} is not {REQUEST_MAGIC!r} (header {bytes(header).hex()})"
        )
    if channels not in (1, 3):
        raise ProtocolError(f"request {sequence}: channels {channels}, expected 1 or 3")
    if width == 0 or height == 0 or width * height * channels > (1 << 31):
        raise ProtocolError(f"request {sequence}: implausible image size {width}x{height}x{channels}")
    shape = (height, width) if channels == 1 else (height, width, 3)
    image = np.empty(shape, dtype=np.uint8)
    need = image.nbytes
    got = _read_exact_into(stream, memoryview(image).cast("B"))
    if got < need:
        raise ProtocolError(
            f"input ended inside request {sequence}'s pixels ({got} of {need} bytes)"
        )
    return sequence, image


# --------------------------------------------------------------------------------------------
# Replies


def keypoints_array(keypoints: Any) -> np.ndarray:
    """Keypoints as an (N, 6) float32 array whose last column holds the int32 octave bits.

    Accepts ``None`` (no keypoints), an array-like Nx2 ``(x, y)`` or Nx6 ``(x, y, size, angle,
    response, octave)``, or a sequence of objects with ``.pt``, ``.size``, ``.angle``,
    ``.response``, ``.octave`` (``cv2.KeyPoint``; missing attributes take the defaults).
    Columns not given take :data:`DEFAULT_SIZE`, :data:`DEFAULT_ANGLE`,
    :data:`DEFAULT_RESPONSE`, :data:`DEFAULT_OCTAVE`.
    """
    if keypoints is None:
        return np.empty((0, 6), dtype=np.float32)
    if not isinstance(keypoints, np.ndarray):
        seq = keypoints if isinstance(keypoints, (list, tuple)) else list(keypoints)
        if len(seq) == 0:
            return np.empty((0, 6), dtype=np.float32)
        if hasattr(seq[0], "pt"):
            return _keypoints_from_objects(seq)
        keypoints = np.asarray(seq, dtype=np.float64)
    arr = keypoints
    if arr.size == 0:
        return np.empty((0, 6), dtype=np.float32)
    if arr.ndim != 2 or arr.shape[1] not in (2, 6):
        raise ValueError(
            f"keypoints must be Nx2 (x, y) or Nx6 (x, y, size, angle, response, octave), got shape {arr.shape}"
        )
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
        raise ValueError(f"keypoints must be numbers, got dtype {arr.dtype}")
    n = arr.shape[0]
    if arr.shape[1] == 2:
        out = np.empty((n, 6), dtype=np.float32)
        out[:, :2] = arr
        out[:, 2] = DEFAULT_SIZE
        out[:, 3] = DEFAULT_ANGLE
        out[:, 4] = DEFAULT_RESPONSE
        out.view(np.int32)[:, 5] = DEFAULT_OCTAVE
        return out
    out = np.array(arr, dtype=np.float32, order="C")  # a copy: the caller's array is left alone
    octave = arr[:, 5]
    if octave.dtype.kind in "iu":
        if octave.min() < -(2**31) or octave.max() >= 2**31:
            raise ValueError("keypoint octaves must fit in int32")
        out.view(np.int32)[:, 5] = octave
    else:
        if not (np.abs(octave) < 2**31).all():  # NaN and infinities fail too
            raise ValueError("keypoint octaves must be finite whole numbers that fit in int32")
        out.view(np.int32)[:, 5] = np.rint(octave).astype(np.int32)
    return out


def _keypoints_from_objects(seq: Sequence[Any]) -> np.ndarray:
    first = seq[0]
    if all(hasattr(first, a) for a in ("size", "angle", "response", "octave")):
        # cv2.KeyPoint and alike: one np.fromiter per attribute, twice as fast as rows of
        # tuples (ORB's 10 000 keypoints: 4.4 ms against 9.2). Their values are float32s
        # already, so the float32 columns hold them exactly.
        n = len(seq)
        out = np.empty((n, 6), dtype=np.float32)
        out[:, :2] = np.fromiter(
            itertools.chain.from_iterable(k.pt for k in seq), np.float32, 2 * n
        ).reshape(n, 2)
        for column, attribute in ((2, "size"), (3, "angle"), (4, "response")):
            get = operator.attrgetter(attribute)
            out[:, column] = np.fromiter(map(get, seq), np.float32, n)
        octave = np.fromiter(map(operator.attrgetter("octave"), seq), np.int64, n)
        if n and (octave.min() < -(2**31) or octave.max() >= 2**31):
            raise ValueError("keypoint octaves must fit in int32")
        out.view(np.int32)[:, 5] = octave
        return out
    else:
        rows = [
            (
                k.pt[0],
                k.pt[1],
                getattr(k, "size", DEFAULT_SIZE),
                getattr(k, "angle", DEFAULT_ANGLE),
                getattr(k, "response", DEFAULT_RESPONSE),
                getattr(k, "octave", DEFAULT_OCTAVE),
            )
            for k in seq
        ]
    return keypoints_array(np.array(rows, dtype=np.float64))


def _check_keypoints(kp: np.ndarray, width: int, height: int) -> None:
    """What the harness checks, so a bad keypoint is reported here, by the detector."""
    n = kp.shape[0]
    if n > MAX_KEYPOINTS:
        raise ValueError(f"{n} keypoints: the protocol allows at most {MAX_KEYPOINTS}")
    if n == 0:
        return
    x, y, size = kp[:, 0], kp[:, 1], kp[:, 2]
    # Fast path: a few whole-array reductions (NaN fails every comparison, and neither these
    # reductions nor the comparisons warn on it, so no np.errstate: entering one costs more
    # than the checks).
    if (
        x.min() >= -0.5
        and x.max() <= width - 0.5
        and y.min() >= -0.5
        and y.max() <= height - 0.5
        and size.min() >= 0
        and np.isfinite(kp[:, 2:5]).all()
    ):
        return
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(kp[:, :5]).all(axis=1)
        bad |= (x < -0.5) | (x > width - 0.5) | (y < -0.5) | (y > height - 0.5) | (size < 0)
    i = int(np.flatnonzero(bad)[0])
    xi, yi, si, ai, ri = (float(v) for v in kp[i, :5])
    raise ValueError(
        f"keypoint {i} of {n} is invalid: x={xi}, y={yi}, size={si}, angle={ai}, "
        f"response={ri} (x must be in [-0.5, {width - 0.5}], y in [-0.5, {height - 0.5}] "
        "for this image, size finite and >= 0, angle and response finite)"
    )


def _descriptor_bytes(descriptors: Any, n: int, kind: str, length: int) -> Any:
    if descriptors is None:
        if n == 0:
            return b""
        raise ValueError(f"{n} keypoints but no descriptors")
    arr = descriptors if isinstance(descriptors, np.ndarray) else np.asarray(descriptors)
    if arr.size == 0 and n == 0:
        return b""
    if arr.ndim != 2 or arr.shape[0] != n or arr.shape[1] != length:
        raise ValueError(
            f"descriptors must be {n}x{length} ({kind}, one row per keypoint, the handshake's "
            f"length {length}), got shape {arr.shape}"
        )
    if kind == "binary":
        if arr.dtype != np.uint8:
            if arr.dtype.kind not in "iub":
                raise ValueError(f"binary descriptors must be uint8 bytes, got dtype {arr.dtype}")
            if arr.dtype.kind != "b" and (arr.min() < 0 or arr.max() > 255):
                raise ValueError("binary descriptors must be bytes (0-255)")
            arr = arr.astype(np.uint8)
        return memoryview(np.ascontiguousarray(arr).reshape(-1).view(np.uint8))
    out = np.ascontiguousarray(arr, dtype="<f4")
    if not np.isfinite(out).all():
        i = int(np.flatnonzero(~np.isfinite(out).all(axis=1))[0])
        raise ValueError(f"descriptor row {i} has a NaN or infinite value")
    return memoryview(out.reshape(-1).view(np.uint8))


def encode_reply(
    sequence: int,
    keypoints: Any,
    descriptors: Any,
    detector_ms: float,
    *,
    descriptor: DescriptorSpec,
    width: int,
    height: int,
) -> bytes:
    """A status-0 reply, after checking keypoints and descriptors as the harness would.

    Raises:
        ValueError: bad keypoints or descriptors (the message names what is wrong).
    """
    return b"".join(_reply_parts(sequence, keypoints, descriptors, detector_ms,
                                 descriptor=descriptor, width=width, height=height))


def _reply_parts(
    sequence: int,
    keypoints: Any,
    descriptors: Any,
    detector_ms: float,
    *,
    descriptor: DescriptorSpec,
    width: int,
    height: int,
) -> List[Any]:
    """:func:`encode_reply`'s header, keypoints and descriptors as separate buffers, which
    ``serve`` hands to one ``os.writev`` without joining them (two copies of ~100 KB saved)."""
    kind, length = _descriptor(descriptor)
    kp = keypoints_array(keypoints)
    _check_keypoints(kp, width, height)
    n = kp.shape[0]
    desc = _descriptor_bytes(descriptors, n, kind, length)
    if not (math.isfinite(detector_ms) and detector_ms >= 0):
        detector_ms = 0.0
    header = _REPLY_HEADER.pack(REPLY_MAGIC, sequence, 0, n, length, detector_ms)
    return [header, memoryview(kp.reshape(-1).view(np.uint8)), desc]


def encode_failure(sequence: int, message: str) -> bytes:
    """A status-1 reply carrying ``message`` (UTF-8, cut to 16 KiB)."""
    data = message.encode("utf-8", errors="replace")
    if len(data) > MAX_MESSAGE_BYTES:
        data = data[:MAX_MESSAGE_BYTES].decode("utf-8", errors="ignore").encode("utf-8")
    return _FAILURE_HEADER.pack(REPLY_MAGIC, sequence, 1, len(data)) + data


@dataclass
class Reply:
    """A decoded reply (what a harness reads)."""

    sequence: int
    status: int
    detector_ms: float = 0.0
    keypoints: Optional[np.ndarray] = None
    """Structured array with fields x, y, size, angle, response (f4) and octave (i4)."""
    descriptors: Optional[np.ndarray] = None
    """N x L uint8 (binary) or float32 (float)."""
    message: Optional[str] = None
    """The status-1 message."""


KEYPOINT_DTYPE = np.dtype(
    [("x", "<f4"), ("y", "<f4"), ("size", "<f4"), ("angle", "<f4"), ("response", "<f4"), ("octave", "<i4")]
)


def decode_reply(read: Callable[[int], bytes], kind: str) -> Reply:
    """Read one reply through ``read(n) -> exactly n bytes`` (a fake harness's side).

    ``kind`` is the handshake's descriptor kind, which says a descriptor element's size.
    """
    head = read(12)
    magic, sequence, status = struct.unpack("<4sII", head)
    if magic != REPLY_MAGIC:
        raise ProtocolError(f"reply magic {magic!r} is not {REPLY_MAGIC!r}")
    if status == 1:
        (count,) = struct.unpack("<I", read(4))
        return Reply(sequence, 1, message=read(count).decode("utf-8"))
    if status != 0:
        raise ProtocolError(f"reply status {status}")
    n, length, ms = struct.unpack("<IId", read(16))
    kp = np.frombuffer(read(24 * n), dtype=KEYPOINT_DTYPE) if n else np.empty(0, KEYPOINT_DTYPE)
    item = np.dtype(np.uint8) if kind == "binary" else np.dtype("<f4")
    raw = read(n * length * item.itemsize) if n else b""
    desc = np.frombuffer(raw, dtype=item).reshape(n, length)
    return Reply(sequence, 0, ms, kp, desc)


# --------------------------------------------------------------------------------------------
# The loop


def _die_with_parent() -> None:
    """Linux: be sent SIGKILL when the parent (the harness) dies. Ignored elsewhere."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _write_all(stream: BinaryIO, data: bytes) -> None:
    view = memoryview(data)
    while view:
        k = stream.write(view)
        if k is None:  # a non-blocking raw stream that took nothing
            continue
        view = view[k:]
    stream.flush()


def _write_parts(stream: BinaryIO, parts: List[Any]) -> None:
    """All of ``parts``, in order: one ``os.writev`` on a real file descriptor (no joined copy),
    else one write each."""
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):
        fd = None
    if fd is None or not hasattr(os, "writev"):
        for part in parts:
            _write_all(stream, part)
        return
    stream.flush()
    views = [memoryview(p) for p in parts if len(p)]
    while views:
        k = os.writev(fd, views)
        while views and k >= len(views[0]):
            k -= len(views[0])
            views.pop(0)
        if views and k:
            views[0] = views[0][k:]


def _failure_message(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def serve(
    detect: DetectFn,
    *,
    name: str,
    descriptor: DescriptorSpec = ("float", 256),
    stdin: Optional[BinaryIO] = None,
    stdout: Optional[BinaryIO] = None,
) -> None:
    """Serve ``detect`` to the vobench harness until it closes the input.

    Writes the handshake, then per request: reads the image (``np.ndarray`` uint8, HxW gray or
    HxWx3 BGR, C-contiguous, a new array each time), calls ``detect(image)``, times it with
    :func:`time.perf_counter` (the reply's detector time), checks and sends the keypoints and
    descriptors. Returns at end of input (the harness stops a detector by closing its
    standard input).

    Args:
        detect: ``detect(image) -> (keypoints, descriptors)``. Keypoints: an array-like Nx2
            ``(x, y)`` or Nx6 ``(x, y, size, angle, response, octave)``, or a list of objects
            with ``.pt``, ``.size``, ``.angle``, ``.response``, ``.octave`` (``cv2.KeyPoint``).
            Missing columns default to size 7 (the FAST patch), angle -1, response 0,
            octave 0. Descriptors: NxL, uint8 for ``"binary"``, float32-castable for
            ``"float"``; ``None`` or empty when N is 0. An array is much cheaper to send than a
            list of objects.
        name: the detector's name (as in ``external:NAME``): letters, digits, ``-_.``, at
            most 40 characters.
        descriptor: ``(kind, length)``: ``("binary", 32)`` or ``("float", 256)``, ...
        stdin, stdout: binary streams to use instead of the process's standard input and
            output (tests, in-process benchmarks).

    If ``detect`` raises, or returns keypoints or descriptors the harness would refuse, the
    reply is a status-1 reply with the message (exception type and text; the traceback goes
    to standard error, which the harness quotes). The harness then stops the detector; the
    loop goes on reading until it does.

    While serving the process's standard output is the protocol's: ``print()`` and
    ``sys.stdout`` go to standard error instead, and so does anything written to file
    descriptor 1 (C libraries), when ``stdout`` is not given.

    Raises:
        ProtocolError: the input is not the protocol (wrong magic, truncated request).
        ValueError: a bad ``name`` or ``descriptor``.
    """
    hello = handshake_line(name, descriptor)
    kind, length = _descriptor(descriptor)
    spec = (kind, length)

    saved_stdout = sys.stdout
    saved_fd: Optional[int] = None
    out: BinaryIO
    if stdout is None:
        # The protocol gets its own descriptor of the real standard output; fd 1 and
        # sys.stdout become standard error so nothing else can reach the stream.
        try:
            sys.stdout.flush()
        except (AttributeError, ValueError, OSError):
            pass
        try:
            saved_fd = os.dup(1)
            proto_fd = os.dup(1)
            os.dup2(2, 1)
            out = os.fdopen(proto_fd, "wb", buffering=0)
        except OSError:
            saved_fd = None
            out = sys.stdout.buffer
    else:
        out = stdout
    inp: BinaryIO = stdin if stdin is not None else sys.stdin.buffer
    sys.stdout = sys.stderr

    if stdin is None and os.environ.get("VOBENCH_DETECTOR_PROTOCOL") is None:
        try:
            if inp.isatty():
                print(
                    f"vobench detector {name!r}: waiting for the harness on standard input. Run "
                    f"it with: vobench run --detector external:{name} --detector-command "
                    f"\"{' '.join([os.path.basename(sys.executable)] + sys.argv)}\"",
                    file=sys.stderr,
                )
        except (AttributeError, ValueError, OSError):
            pass

    _die_with_parent()
    try:
        _write_all(out, hello)
        while True:
            request = decode_request(inp)
            if request is None:
                return
            sequence, image = request
            height, width = image.shape[:2]
            try:
                start = time.perf_counter()
                result = detect(image)
                ms = (time.perf_counter() - start) * 1e3
                try:
                    keypoints, descriptors = result
                except (TypeError, ValueError):
                    raise TypeError(
                        "detect must return (keypoints, descriptors), got "
                        f"{type(result).__name__}"
                    ) from None
                parts = _reply_parts(
                    sequence, keypoints, descriptors, ms,
                    descriptor=spec, width=width, height=height,
                )
            except Exception as exc:  # the detector's fault: tell the harness
                traceback.print_exc(file=sys.stderr)
                parts = [encode_failure(sequence, _failure_message(exc))]
            try:
                _write_parts(out, parts)
            except BrokenPipeError:
                return  # the harness is gone
    finally:
        sys.stdout = saved_stdout
        if saved_fd is not None:
            try:
                out.close()
                os.dup2(saved_fd, 1)
                os.close(saved_fd)
            except OSError:
                pass
