"""``animation.html``: a run replayed into Meshcat after it, saved as standalone HTML."""

from __future__ import annotations

import base64
import re
import struct
from pathlib import Path

import numpy as np
import pytest

from hom.commands import Command, FingerCommand, Phase, Timeline
from hom.errors import HomError
from hom.sim.animation import FPS, frame_states, try_write_animation

# --------------------------------------------------------------- reading the static HTML
# StaticHtml() embeds each Meshcat message as a base64 msgpack ``data:`` URL; msgpack is
# not a dependency, so a small decoder for the types Meshcat writes.

_FIXED = {0xCA: ">f", 0xCB: ">d", 0xCC: ">B", 0xCD: ">H", 0xCE: ">I", 0xCF: ">Q",
          0xD0: ">b", 0xD1: ">h", 0xD2: ">i", 0xD3: ">q"}
_LEN = {0xC4: ">B", 0xC5: ">H", 0xC6: ">I", 0xD9: ">B", 0xDA: ">H", 0xDB: ">I",
        0xDC: ">H", 0xDD: ">I", 0xDE: ">H", 0xDF: ">I"}


def _unpack(b: bytes, i: int = 0):
    c = b[i]
    i += 1
    if c <= 0x7F:
        return c, i
    if c >= 0xE0:
        return c - 0x100, i
    if c <= 0x8F:
        return _items(b, i, c & 0x0F, pairs=True)
    if c <= 0x9F:
        return _items(b, i, c & 0x0F, pairs=False)
    if c <= 0xBF:
        n = c & 0x1F
        return b[i:i + n].decode(), i + n
    if c == 0xC0:
        return None, i
    if c in (0xC2, 0xC3):
        return c == 0xC3, i
    if c in _FIXED:
        n = struct.calcsize(_FIXED[c])
        return struct.unpack(_FIXED[c], b[i:i + n])[0], i + n
    if c in _LEN:
        k = struct.calcsize(_LEN[c])
        n = struct.unpack(_LEN[c], b[i:i + k])[0]
        i += k
        if c <= 0xC6:
            return bytes(b[i:i + n]), i + n
        if c <= 0xDB:
            return b[i:i + n].decode(), i + n
        return _items(b, i, n, pairs=c >= 0xDE)
    raise ValueError(f"msgpack byte 0x{c:02x} not handled")


def _items(b: bytes, i: int, n: int, pairs: bool):
    out: dict | list = {} if pairs else []
    for _ in range(n):
        if pairs:
            k, i = _unpack(b, i)
            out[k], i = _unpack(b, i)
        else:
            v, i = _unpack(b, i)
            out.append(v)
    return out, i


def messages(html: str) -> list[dict]:
    pat = r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"\)'
    return [_unpack(base64.b64decode(m.group(1)))[0] for m in re.finditer(pat, html)]


def animation(html: str) -> dict:
    anims = [m for m in messages(html) if m["type"] == "set_animation"]
    assert len(anims) == 1
    return anims[0]


def tracks(anim: dict) -> dict[str, dict[str, np.ndarray]]:
    """Per animated path, ``.position`` / ``.quaternion`` keyframe values by frame."""
    out = {}
    for a in anim["animations"]:
        out[a["path"]] = {}
        for tr in a["clip"]["tracks"]:
            keys = sorted(tr["keys"], key=lambda k: k["time"])
            assert [k["time"] for k in keys] == list(range(len(keys)))
            out[a["path"]][tr["name"]] = np.array([k["value"] for k in keys])
    return out


def assert_self_contained(html: str) -> None:
    """Everything needed to render is inline: no scripts, styles or server to fetch from."""
    # No tag loads anything (the JavaScript, meshcat's own, is inline: megabytes of it).
    assert re.search(r"<(script|link|img|iframe|object|embed)\b[^>]*\b(src|href)\s*=",
                     html) is None
    assert "MeshCat.Viewer" in html and len(html) > 1_000_000
    assert "viewer.connect" not in html  # the served page connects its websocket; this not
    assert re.search(r"(localhost|127\.0\.0\.1):\d", html) is None
    # Every message, meshes included, is an inline data: URL.
    assert re.search(r'fetch\("(?!data:)', html) is None


# ------------------------------------------------------------------------------- tests
def test_frame_states_sample_latest_state_at_30_fps():
    t = np.arange(0.0, 0.1, 0.002)  # 50 samples, the controller's 500 Hz, last 0.098 s
    q = t[:, None] * np.array([1.0, -2.0])
    times, qs = frame_states(t, q)
    # Frames 0, 1/30, 2/30 and one at 0.1 (>= the log's end) showing the final state.
    assert times == pytest.approx(np.arange(4) / FPS)
    assert qs[:, 0] == pytest.approx([0.0, 0.032, 0.066, 0.098])
    assert qs[:, 1] == pytest.approx(-2 * qs[:, 0])
    one_t, one_q = frame_states(np.array([0.0]), np.array([[3.0]]))
    assert one_t.tolist() == [0.0] and one_q.tolist() == [[3.0]]
    with pytest.raises(HomError, match="logged no states"):
        frame_states(np.zeros(0), np.zeros((0, 2)))


def _timeline(duration: float) -> Timeline:
    """Finger 2 opens (separation 20 mm/s), so its links move over the run."""
    move = Command(fingers={2: FingerCommand(mode="free", v_ref=[0, 0, 0, 0.02, 0, 0])})
    return Timeline([Phase("open", move, duration)])


def _body_path(anim_tracks: dict, body: str) -> str:
    (path,) = [p for p in anim_tracks if p.endswith("/" + body)]
    return path


def test_experiment_writes_animation_twice_in_one_process(tmp_path: Path, capsys):
    from hom.experiments.common import execute
    from hom.hands.search import load_hand

    duration = 0.3
    out_a, out_b = tmp_path / "a", tmp_path / "b"
    ex = execute("tiny", load_hand("custom_a"), _timeline(duration), out_a, progress=False,
                 watch_fingers=(2,))
    html = (out_a / "animation.html").read_text()
    assert_self_contained(html)
    anim = animation(html)
    assert anim["options"]["play"] is True
    tr = tracks(anim)
    log_t = np.array([x.t for x in ex.log])
    n_frames = int(np.ceil(log_t[-1] * FPS - 1e-9)) + 1
    assert {a["clip"]["fps"] for a in anim["animations"]} == {FPS}

    # Finger 2's distal link: one pose per frame, moving, and where the plant puts it.
    sim = ex.run.sim
    body = sim.fingers[1].body_name
    path = _body_path(tr, body)
    pos, quat = tr[path][".position"], tr[path][".quaternion"]
    assert pos.shape == (n_frames, 3) and quat.shape == (n_frames, 4)
    assert np.ptp(pos, axis=0).max() > 1e-3  # it moved by more than a millimetre
    _, qs = frame_states(log_t, np.array([x.q for x in ex.log]))
    plant = sim.plant
    ctx = plant.CreateDefaultContext()
    for k in (0, n_frames // 2, n_frames - 1):
        plant.SetPositions(ctx, qs[k])
        X = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName(body, sim.hand))
        assert pos[k] == pytest.approx(X.translation(), abs=1e-9)
        w, x, y, z = X.rotation().ToQuaternion().wxyz()
        assert abs(np.dot(quat[k], [x, y, z, w])) == pytest.approx(1.0, abs=1e-9)  # xyzw
    # The cylinder and the hand's meshes are in the page, drawn as illustration geometry.
    objs = {m["path"] for m in messages(html) if m["type"] == "set_object"}
    assert any(p.endswith("/cylinder") for p in objs) and any("custom_a" in p for p in objs)
    assert not any("collision" in p for p in objs)

    # A second run (another hand) in the same process: its own scene and animation only.
    ex_b = execute("tiny", load_hand("custom_b"), _timeline(0.1), out_b, progress=False)
    html_b = (out_b / "animation.html").read_text()
    assert_self_contained(html_b)
    paths_b = {m.get("path", "") for m in messages(html_b)}
    assert any("custom_b" in p for p in paths_b) and not any("custom_a" in p for p in paths_b)
    tr_b = tracks(animation(html_b))
    n_b = int(np.ceil(ex_b.log[-1].t * FPS - 1e-9)) + 1
    assert {len(v[".position"]) for v in tr_b.values()} == {n_b}
    assert "warning" not in capsys.readouterr().err


def test_failed_animation_warns_once_and_writes_nothing(tmp_path: Path, capsys):
    class EmptyRun:  # a run that never logged a state
        class controller:  # noqa: N801
            log: list = []

    path = tmp_path / "animation.html"
    assert try_write_animation(EmptyRun(), path) is None
    assert not path.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning: no animation written")
