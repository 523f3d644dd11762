"""The 3-D viewer: what each grasp shows, the offline page, and the live server."""

from __future__ import annotations

import json
import threading
import time
import urllib.request
from pathlib import Path

from tests.sim.conftest import load_references

from dexgys.data.records import validate_record
from dexgys.hands import load_hand
from dexgys.viz.viewer import grasp_views, serve, verdict_line, write_html


def _records() -> list:
    recs = [r for r in load_references("shadow") if r["obj_id"] == "R_cylinder"]
    return [(i, validate_record(r, i, dof=22, require_text=False)) for i, r in enumerate(recs)]


def test_verdict_lines() -> None:
    assert verdict_line(None) is None
    assert verdict_line({"success": True, "protocol": "dgb-fc"}) == "success (dgb-fc)"
    line = verdict_line({"success": False, "protocol": "dgb-fc", "failure_reason": "slip", "detail": "moved 6 cm"})
    assert line == "failed (dgb-fc): slip: moved 6 cm"


def test_grasp_views_show_contacts_and_verdicts(ref_objects) -> None:
    obj = ref_objects["R_cylinder"]
    evals = {0: {"index": 0, "success": True, "protocol": "dgb-fc", "contacts": ["robot0:palm"]}}
    views = grasp_views(load_hand("shadow"), obj, _records(), evals)
    wrap, far = views[0], views[1]
    assert wrap.verdict == "success (dgb-fc)" and far.verdict is None
    assert wrap.contact_links is not None and wrap.contacts == ["robot0:palm"]
    assert len(wrap.contact_points) > 10 and len(far.contact_points) == 0  # the far grasp touches nothing
    # Contact points lie on the object's surface (within the contact distance).
    import torch

    sd, _ = obj.signed_distance(torch.as_tensor(wrap.contact_points, dtype=torch.float32))
    assert (sd.numpy() < 0.005).all()
    assert "reference wrap grasp" in wrap.markdown() and "not evaluated" in far.caption()


def test_html_page_is_self_contained(ref_objects, tmp_path: Path) -> None:
    views = grasp_views(load_hand("shadow"), ref_objects["R_cylinder"], _records()[:2])
    out = tmp_path / "v.html"
    size = write_html(out, ref_objects["R_cylinder"], views, title="two grasps")
    text = out.read_text()
    assert size == len(text.encode()) and "__VISER_EMBED_DATA__" in text and "<title>two grasps</title>" in text
    assert "0-3 s</b> #0" in text and "3-6 s</b> #1" in text
    # Nothing is fetched from the network: no http(s) script or stylesheet sources.
    assert 'src="http' not in text and 'href="http' not in text


def test_live_viewer_serves_its_page(ref_objects) -> None:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    views = grasp_views(load_hand("shadow"), ref_objects["R_cylinder"], _records()[:2])
    stop = threading.Event()
    thread = threading.Thread(target=serve, args=(ref_objects["R_cylinder"], views, port), kwargs={"stop": stop})
    thread.start()
    try:
        page = None
        for _ in range(100):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as r:
                    page = r.read().decode()
                break
            except OSError:
                time.sleep(0.1)
        assert page is not None and "<html" in page.lower()
    finally:
        stop.set()
        thread.join(30)
    assert not thread.is_alive()
    json.dumps([v.caption() for v in views])  # captions are plain text
