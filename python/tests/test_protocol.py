"""The detector side of the protocol, driven in a subprocess by a pure-Python fake harness
that encodes requests and decodes replies by docs/external-detectors.md on its own (struct
only), not with the package's helpers."""

from __future__ import annotations

import io
import json
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import DETECTORS

from vobench import detector as vd


class FakeHarness:
    """Starts a detector script and speaks the harness's side."""

    def __init__(self, mode: str, env: dict, argv=None):
        self.proc = subprocess.Popen(
            argv or [sys.executable, str(DETECTORS / "modes.py"), mode],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env={**env, "VOBENCH_DETECTOR_PROTOCOL": "1"},
        )
        self.sequence = 0

    @classmethod
    def for_script(cls, script, env: dict) -> "FakeHarness":
        return cls("", env, [sys.executable, str(script)])

    def read(self, n: int) -> bytes:
        data = self.proc.stdout.read(n)
        assert data is not None and len(data) == n, f"expected {n} bytes, got {data!r}"
        return data

    def handshake(self) -> dict:
        line = self.proc.stdout.readline()
        assert line.endswith(b"\n"), line
        return json.loads(line.decode("utf-8"))

    def send(self, image: np.ndarray, sequence=None) -> None:
        h, w = image.shape[:2]
        c = 1 if image.ndim == 2 else image.shape[2]
        seq = self.sequence if sequence is None else sequence
        self.proc.stdin.write(b"VBIM" + struct.pack("<IIII", seq, w, h, c) + image.tobytes())
        self.proc.stdin.flush()
        self.sequence += 1

    def reply(self, length: int, item: int) -> dict:
        magic, seq, status = struct.unpack("<4sII", self.read(12))
        assert magic == b"VBKP"
        if status == 1:
            (count,) = struct.unpack("<I", self.read(4))
            return {"sequence": seq, "status": 1, "message": self.read(count).decode("utf-8")}
        assert status == 0, status
        n, l, ms = struct.unpack("<IId", self.read(16))
        kps = [struct.unpack("<fffffi", self.read(24)) for _ in range(n)]
        desc = self.read(n * l * item)
        return {"sequence": seq, "status": 0, "n": n, "length": l, "ms": ms, "keypoints": kps, "desc": desc}

    def close(self, timeout: float = 10.0) -> tuple:
        self.proc.stdin.close()
        rc = self.proc.wait(timeout=timeout)
        rest = self.proc.stdout.read()
        err = self.proc.stderr.read().decode("utf-8", "replace")
        return rc, rest, err


def gray(w=64, h=48, first=0):
    img = (np.arange(w * h, dtype=np.uint32).reshape(h, w) % 251).astype(np.uint8)
    img[0, 0] = first
    return img


def test_handshake_replies_sequence_and_clean_exit(env_with_package):
    hx = FakeHarness("binary", env_with_package)
    hello = hx.handshake()
    assert hello == {
        "protocol": "vobench-detector",
        "version": 1,
        "name": "test-binary",
        "descriptor": {"kind": "binary", "length": 32, "norm": "hamming"},
    }
    for k in range(3):
        img = gray(first=10 * k)
        hx.send(img)
        r = hx.reply(32, 1)
        assert r["sequence"] == k and r["status"] == 0
        assert r["n"] == 3 and r["length"] == 32
        assert 0 <= r["ms"] < 1000
        x, y, size, angle, response, octave = r["keypoints"][1]
        assert (x, y, size, angle, response, octave) == (63.0, 47.0, 31.0, 90.0, 1.5, 3)
        assert r["keypoints"][2][5] == -1  # negative octave survives as i32
        assert r["keypoints"][0][:2] == (0.0, 0.0)
        assert r["desc"][:3] == bytes([10 * k, 10 * k + 1, 10 * k + 2])
        assert r["desc"][32] == 10 * k + 1  # row 1 starts at first + 1
    rc, rest, err = hx.close()
    assert rc == 0, err
    assert rest == b""


def test_colour_image_and_defaults_for_xy(env_with_package):
    hx = FakeHarness("xy", env_with_package)
    hx.handshake()
    img = np.zeros((20, 30, 3), np.uint8)
    img[..., 2] = 200
    hx.send(img)
    r = hx.reply(32, 1)
    assert r["status"] == 0 and r["n"] == 3
    for kp in r["keypoints"]:
        assert kp[2:] == (7.0, -1.0, 0.0, 0)  # size 7 (FAST patch), angle -1, response 0, octave 0
    assert hx.close()[0] == 0


def test_float_descriptors_from_keypoint_objects(env_with_package):
    hx = FakeHarness("float", env_with_package)
    hello = hx.handshake()
    assert hello["descriptor"] == {"kind": "float", "length": 64, "norm": "l2"}
    hx.send(gray())
    r = hx.reply(64, 4)
    assert r["n"] == 3 and r["length"] == 64
    desc = np.frombuffer(r["desc"], "<f4").reshape(3, 64)
    assert np.allclose(desc, np.arange(192).reshape(3, 64) / 100.0)
    assert r["keypoints"][1][:5] == (63.0, 47.0, 31.0, 90.0, 1.5)
    assert hx.close()[0] == 0


def test_zero_keypoints(env_with_package):
    hx = FakeHarness("empty", env_with_package)
    hx.handshake()
    hx.send(gray())
    r = hx.reply(32, 1)
    assert r["status"] == 0 and r["n"] == 0 and r["length"] == 32 and r["desc"] == b""
    assert hx.close()[0] == 0


def test_exception_gives_status_1_and_serving_goes_on(env_with_package):
    hx = FakeHarness("raise", env_with_package)
    hx.handshake()
    hx.send(gray(first=255))
    r = hx.reply(32, 1)
    assert r["status"] == 1 and r["sequence"] == 0
    assert r["message"].startswith("RuntimeError: boom on a (48, 64) image")
    hx.send(gray(first=3))  # harmless: the harness would have killed it
    r = hx.reply(32, 1)
    assert r["status"] == 0 and r["sequence"] == 1
    rc, _, err = hx.close()
    assert rc == 0
    assert "Traceback" in err and "boom" in err  # the harness quotes standard error


def test_bad_keypoint_is_reported_by_the_detector(env_with_package):
    hx = FakeHarness("badkp", env_with_package)
    hx.handshake()
    hx.send(gray())
    r = hx.reply(32, 1)
    assert r["status"] == 1
    assert "keypoint 1 of 2" in r["message"] and "x=69.0" in r["message"]
    assert hx.close()[0] == 0


def test_prints_go_to_stderr_not_the_protocol(env_with_package):
    hx = FakeHarness("print", env_with_package)
    hx.handshake()
    for _ in range(2):
        hx.send(gray())
        r = hx.reply(32, 1)
        assert r["status"] == 0 and r["n"] == 3
    rc, rest, err = hx.close()
    assert rc == 0 and rest == b""
    assert err.count("a print() from the detector") == 2
    assert err.count("a write to fd 1 from the detector") == 2


def test_eof_before_any_request_exits_0(env_with_package):
    hx = FakeHarness("binary", env_with_package)
    hx.handshake()
    rc, rest, err = hx.close()
    assert rc == 0 and rest == b"", err


def test_wrong_magic_is_a_protocol_error(env_with_package):
    hx = FakeHarness("binary", env_with_package)
    hx.handshake()
    hx.proc.stdin.write(b"XXXX" + b"\0" * 16)
    rc, rest, err = hx.close()
    assert rc != 0 and "ProtocolError" in err and "VBIM" in err


# ---------------------------------------------------------------------------------------------
# In-process: the helpers and the cost


def test_handshake_validation():
    with pytest.raises(ValueError):
        vd.handshake_line("bad name!", ("binary", 32))
    with pytest.raises(ValueError):
        vd.handshake_line("ok", ("binary", 0))
    with pytest.raises(ValueError):
        vd.handshake_line("ok", ("text", 8))
    assert json.loads(vd.handshake_line("a" * 40, {"kind": "float", "length": 4096}))["name"] == "a" * 40


def test_serve_in_process_round_trip():
    img = gray(w=10, h=8)
    stdin = io.BytesIO(vd.encode_request(0, img) + vd.encode_request(1, img))
    stdout = io.BytesIO()
    seen = []

    def detect(image):
        seen.append(image.shape)
        return [[1.0, 2.0]], np.full((1, 4), 0.5, np.float32)

    vd.serve(detect, name="inproc", descriptor=("float", 4), stdin=stdin, stdout=stdout)
    out = io.BytesIO(stdout.getvalue())
    assert json.loads(out.readline())["name"] == "inproc"
    for seq in (0, 1):
        r = vd.decode_reply(lambda n: out.read(n), "float")
        assert r.sequence == seq and r.status == 0
        assert r.keypoints["x"][0] == 1.0 and r.keypoints["size"][0] == 7.0
        assert r.descriptors.tolist() == [[0.5] * 4]
    assert out.read() == b""
    assert seen == [(8, 10), (8, 10)]


def _protocol_cost(images: int = 40):
    """Per image: unpack the request + call detect + pack the reply, in process (detect
    returns precomputed arrays), for a 1241x376 gray image, 2000 keypoints, 32-byte
    descriptors. Returns (median ms per image, reply bytes)."""
    rng = np.random.default_rng(0)
    w, h, n = 1241, 376, 2000
    img = rng.integers(0, 256, (h, w), dtype=np.uint8)
    request = vd.encode_request(0, img)
    kp = np.column_stack(
        [rng.uniform(0, w - 1, n), rng.uniform(0, h - 1, n), np.full(n, 31.0), rng.uniform(0, 360, n),
         rng.uniform(0, 1, n), rng.integers(0, 8, n)]
    ).astype(np.float32)
    desc = rng.integers(0, 256, (n, 32), dtype=np.uint8)

    class Sink:
        """Counts the reply's bytes: every write after the handshake line."""

        size = 0
        handshake_seen = False

        def write(self, b):
            if self.handshake_seen:
                self.size += len(b)
            self.handshake_seen = True
            return len(b)

        def flush(self):
            pass

    times = []
    for _ in range(images):
        stdin, sink = io.BytesIO(request), Sink()
        # serve's handshake and loop for one image, timed as a whole.
        t = time.perf_counter()
        vd.serve(lambda im: (kp, desc), name="bench", descriptor=("binary", 32), stdin=stdin, stdout=sink)
        times.append((time.perf_counter() - t) * 1e3)
    return float(np.median(times)), sink.size


def test_serve_writes_the_whole_reply():
    # The cost itself is a benchmark's (python/benchmarks/protocol_cost.py, and the harness's
    # crates/vo-vision/examples/external_cost.rs), not a timed test's: printed only.
    ms, size = _protocol_cost()
    assert size == 28 + 2000 * 24 + 2000 * 32
    print(f"\nprotocol cost per image (Python side, 1241x376 gray, 2000 kp, 32 B desc): {ms:.3f} ms")


# ---------------------------------------------------------------------------------------------
# The examples, on a carried KITTI image, through the fake harness


@pytest.mark.parametrize(
    "script, name, kind, length",
    [("tiny_detector.py", "tiny", "float", 64), ("orb_detector.py", "orb-python", "binary", 32)],
)
def test_example_detectors_answer_a_kitti_image(env_with_package, script, name, kind, length):
    if script == "orb_detector.py":
        pytest.importorskip("cv2")
    from conftest import EXAMPLES, REPO
    png = REPO / "crates" / "vo-dataset" / "testdata" / "kitti" / "sequences" / "06" / "image_0" / "000000.png"
    cv2 = pytest.importorskip("cv2")
    img = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    hx = FakeHarness.for_script(EXAMPLES / script, env_with_package)
    hello = hx.handshake()
    assert hello["name"] == name and hello["descriptor"]["kind"] == kind and hello["descriptor"]["length"] == length
    hx.send(img)
    r = hx.reply(length, 1 if kind == "binary" else 4)
    assert r["status"] == 0, r.get("message")
    assert 500 < r["n"] <= 10_000
    h, w = img.shape
    xy = np.array([k[:2] for k in r["keypoints"]])
    assert (xy[:, 0] >= -0.5).all() and (xy[:, 0] <= w - 0.5).all() and (xy[:, 1] <= h - 0.5).all()
    if kind == "float":
        d = np.frombuffer(r["desc"], "<f4").reshape(r["n"], length)
        assert np.allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-3)
    assert hx.close()[0] == 0
