"""An interactive 3-D view of grasps on their object, with viser (a web viewer made for robotics scenes).

The object is drawn part by part (one colour per part, named in the legend), each grasp's hand over it, the
links the evaluation found touching the object in cyan and the hand's surface points within
`CONTACT_DISTANCE` of the object as red dots; the sentence and the verdict (success, failure reason and its
detail, from an `evaluate-grasps` file) go with each grasp. `serve` runs a live viewer with a slider and buttons
to step through the grasps; `write_html` writes one self-contained page (viser's client and the scene inlined,
no network needed) where the page's timeline steps through the grasps, one every `HTML_SECONDS_PER_GRASP`.
"""

from __future__ import annotations

import contextlib
import io
import socket
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
import trimesh

from dexgys.atomic import write_text_atomic
from dexgys.errors import DexgysError
from dexgys.viz.palette import (
    VIEWER_CONTACT_LINK_RGB,
    VIEWER_CONTACT_POINT_RGB,
    VIEWER_HAND_RGB,
    VIEWER_PART_RGB,
    part_color,
)
from dexgys.viz.render import posed_hand_meshes

CONTACT_DISTANCE = 0.005  # m: hand surface points this close to the object are drawn as contacts
HTML_SECONDS_PER_GRASP = 3.0  # s each grasp shows in the page's timeline


class ViewerError(DexgysError, RuntimeError):
    """The viewer could not start (no free port) or a page could not be made."""


@dataclass
class GraspView:
    """What the viewer shows of one grasp: its hand (object frame), contacts, sentence and verdict."""

    index: int
    text: str
    hand: trimesh.Trimesh
    contact_links: trimesh.Trimesh | None = None
    contact_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    verdict: str | None = None
    contacts: list[str] = field(default_factory=list)

    def caption(self) -> str:
        """One line for a label: the record index, the verdict and the sentence (shortened)."""
        text = self.text if len(self.text) <= 80 else self.text[:77] + "..."
        return f"#{self.index} {self.verdict or 'not evaluated'}" + (f" | {text}" if text else "")

    def markdown(self) -> str:
        """The grasp's panel text: sentence, verdict, touching links."""
        lines = [f"**grasp {self.index}**", "", f"*{self.text}*" if self.text else "*(no sentence)*", ""]
        lines.append(f"verdict: {self.verdict}" if self.verdict else "verdict: not evaluated (give --eval)")
        if self.contacts:
            lines += ["", "touching: " + ", ".join(self.contacts)]
        return "\n".join(lines)


def verdict_line(row: dict[str, Any] | None) -> str | None:
    """'success (dgb-fc)' or 'failed (dgb-fc): slip: detail' of an evaluate-grasps row; None without one."""
    if row is None:
        return None
    proto = row.get("protocol") or "?"
    if row.get("success"):
        return f"success ({proto})"
    detail = str(row.get("detail") or "").strip()
    return f"failed ({proto}): {row.get('failure_reason') or 'unknown'}" + (f": {detail}" if detail else "")


def posed_links(hand: Any, pose: np.ndarray) -> dict[str, trimesh.Trimesh]:
    """The hand's surface mesh of each link, posed (object frame), by link name."""
    posed = posed_hand_meshes(hand, np.asarray(pose, dtype=np.float64))
    return {hand.link_names[link]: mesh for link, mesh in posed.items()}


def contact_points(hand_mesh: trimesh.Trimesh, asset: Any, distance: float = CONTACT_DISTANCE) -> np.ndarray:
    """Vertices of the hand's surface within `distance` of the object's surface (or inside it), [k, 3]."""
    verts = np.asarray(hand_mesh.vertices, dtype=np.float64)
    if not len(verts):
        return np.zeros((0, 3))
    sd, _ = asset.signed_distance(torch.as_tensor(verts, dtype=torch.float32))
    return verts[sd.detach().cpu().numpy() < distance]


def _concatenate(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    # trimesh types concatenate as returning any Geometry; meshes in give a mesh out.
    return cast(trimesh.Trimesh, trimesh.util.concatenate(meshes))


def grasp_views(
    hand: Any, asset: Any, records: list[tuple[int, Any]], evals: dict[int, dict[str, Any]] | None = None
) -> list[GraspView]:
    """One GraspView per (index, record): the posed hand, its contacts and, with `evals`, its verdict."""
    views = []
    for i, rec in records:
        links = posed_links(hand, np.asarray(rec.dex_grasp, dtype=np.float64))
        row = (evals or {}).get(i)
        touching = [str(c) for c in (row or {}).get("contacts") or []]
        inside = [m for name, m in links.items() if name in touching]
        whole = _concatenate(list(links.values()))
        views.append(
            GraspView(
                index=i,
                text=str(getattr(rec, "guidance", "") or ""),
                hand=_concatenate([m for name, m in links.items() if name not in touching]) if inside else whole,
                contact_links=_concatenate(inside) if inside else None,
                contact_points=contact_points(whole, asset),
                verdict=verdict_line(row),
                contacts=touching,
            )
        )
    return views


def _start_server(port: int | None, host: str = "127.0.0.1") -> Any:
    """A viser server on `port` (None: a free one), quiet."""
    import viser  # local: seconds to import (measured 2.7 s), and only the server needs it

    if port is None:
        with socket.socket() as s:
            s.bind((host, 0))
            port = int(s.getsockname()[1])
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints its address banner
            return viser.ViserServer(host=host, port=port, verbose=False)
    except OSError as exc:
        raise ViewerError(f"cannot start the viewer on {host}:{port} ({exc.strerror or exc})") from None


def _object_nodes(server: Any, asset: Any) -> list[tuple[str, tuple[int, int, int]]]:
    """Add the object, one mesh per part; returns (part label, colour) for the legend."""
    legend = []
    for k, part in enumerate(asset.part_names):
        mesh = asset.part_mesh(part)
        if not len(mesh.faces):
            continue
        rgb = part_color(k, VIEWER_PART_RGB)
        server.scene.add_mesh_simple(
            f"/object/{part}",
            np.asarray(mesh.vertices, dtype=np.float32),
            np.asarray(mesh.faces, dtype=np.uint32),
            color=rgb,
            side="double",
        )
        legend.append((asset.part_labels.get(part, part), rgb))
    return legend


def _grasp_nodes(server: Any, view: GraspView, visible: bool) -> list[Any]:
    """Add one grasp's nodes (hand, touching links, contact points); returns their handles."""
    base = f"/grasps/g{view.index}"
    nodes = [
        server.scene.add_mesh_simple(
            f"{base}/hand",
            np.asarray(view.hand.vertices, dtype=np.float32),
            np.asarray(view.hand.faces, dtype=np.uint32),
            color=VIEWER_HAND_RGB,
            visible=visible,
        )
    ]
    if view.contact_links is not None:
        nodes.append(
            server.scene.add_mesh_simple(
                f"{base}/touching",
                np.asarray(view.contact_links.vertices, dtype=np.float32),
                np.asarray(view.contact_links.faces, dtype=np.uint32),
                color=VIEWER_CONTACT_LINK_RGB,
                visible=visible,
            )
        )
    if len(view.contact_points):
        nodes.append(
            server.scene.add_point_cloud(
                f"{base}/contacts",
                np.asarray(view.contact_points, np.float32),
                colors=VIEWER_CONTACT_POINT_RGB,
                point_size=0.003,
                visible=visible,
            )
        )
    return nodes


def _legend(legend: list[tuple[str, tuple[int, int, int]]], obj_line: str) -> str:
    parts = ", ".join(f"<span style='color:rgb{rgb}'>&#9632;</span> {name}" for name, rgb in legend)
    return (
        f"**{obj_line}**\n\nparts: {parts}\n\nhand: blue; links touching (evaluation): cyan; "
        f"hand points within {CONTACT_DISTANCE * 1000:.0f} mm of the object: red"
    )


def _camera(server: Any, asset: Any, first: GraspView | None = None) -> None:
    """Point the initial camera at the object from the side the first grasp's hand is on, a little above, z up."""
    lo, hi = asset.mesh.bounds
    centre, radius = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
    side = np.array([1.0, -1.0, 0.0])
    if first is not None and len(first.hand.vertices):
        d = np.asarray(first.hand.vertices).mean(0) - centre
        d[2] = 0.0
        if np.linalg.norm(d) > 1e-6:
            side = d
    eye = side / np.linalg.norm(side) + np.array([0.0, 0.0, 0.6])
    server.scene.set_up_direction("+z")
    server.initial_camera.position = tuple(centre + max(2.4 * radius, 0.3) * eye / np.linalg.norm(eye))
    server.initial_camera.look_at = tuple(centre)


def write_html(path: Path, asset: Any, views: list[GraspView], title: str = "") -> int:
    """Write a self-contained page of the grasps (opens offline); its timeline steps through them. Bytes written."""
    server = _start_server(None)
    try:
        _camera(server, asset, views[0] if views else None)
        _object_nodes(server, asset)
        groups = [_grasp_nodes(server, v, k == 0) for k, v in enumerate(views)]
        serializer = server.get_scene_serializer()
        for k in range(len(views)):
            for j, nodes in enumerate(groups):
                for n in nodes:
                    n.visible = j == k
            serializer.insert_sleep(HTML_SECONDS_PER_GRASP if len(views) > 1 else 0.0)
        html = serializer.as_html()
    finally:
        _stop(server)
    if title:
        html = html.replace("<title>Viser</title>", f"<title>{_escape(title)}</title>", 1)
    html = html.replace("</body>", _overlay(asset, views, title) + "</body>", 1)
    write_text_atomic(path, html)
    return len(html.encode())


def _overlay(asset: Any, views: list[GraspView], title: str) -> str:
    """A fixed panel over the page: the object, the colours, and each grasp's time in the timeline with its text."""
    step = HTML_SECONDS_PER_GRASP
    rows = "".join(
        f"<li><b>{k * step:.0f}-{(k + 1) * step:.0f} s</b> {_escape(v.caption())}</li>" for k, v in enumerate(views)
    )
    parts = ", ".join(
        f"<span style='color:rgb{part_color(k, VIEWER_PART_RGB)}'>&#9632;</span> {_escape(asset.part_labels.get(p, p))}"
        for k, p in enumerate(asset.part_names)
    )
    return (
        "<div id='dexgys-grasps' style='position:fixed;top:8px;right:8px;max-width:380px;max-height:60vh;"
        "overflow:auto;background:rgba(255,255,255,0.9);font:12px sans-serif;padding:6px 10px;"
        "border-radius:6px;z-index:1000'>"
        f"<b>{_escape(title or asset.obj_id)}</b><br>object {_escape(asset.obj_id)} ({_escape(asset.category)}); "
        f"parts: {parts}<br>hand blue, links touching cyan, contact points red; "
        f"the timeline below steps through the grasps:<ol start='0' style='padding-left:18px;margin:4px 0'>"
        f"{rows}</ol></div>"
    )


def _stop(server: Any) -> None:
    """Stop a viser server without its goodbye line."""
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def serve(
    asset: Any, views: list[GraspView], port: int, host: str = "127.0.0.1", stop: threading.Event | None = None
) -> Any:
    """Run the live viewer (slider and buttons step through the grasps) until `stop` is set or Ctrl-C."""
    server = _start_server(port, host)
    _camera(server, asset, views[0] if views else None)
    legend = _object_nodes(server, asset)
    groups = [_grasp_nodes(server, v, k == 0) for k, v in enumerate(views)]
    server.gui.add_markdown(_legend(legend, f"{asset.obj_id} ({asset.category})"))
    panel = server.gui.add_markdown(views[0].markdown())
    slider = server.gui.add_slider(
        "grasp", min=0, max=max(1, len(views) - 1), step=1, initial_value=0, disabled=len(views) < 2
    )
    prev_b = server.gui.add_button("previous")
    next_b = server.gui.add_button("next")

    def show(k: int) -> None:
        for j, nodes in enumerate(groups):
            for n in nodes:
                n.visible = j == k
        panel.content = views[k].markdown()

    @slider.on_update
    def _(_: Any) -> None:
        show(int(slider.value))

    @prev_b.on_click
    def _(_: Any) -> None:
        slider.value = (int(slider.value) - 1) % len(views)

    @next_b.on_click
    def _(_: Any) -> None:
        slider.value = (int(slider.value) + 1) % len(views)

    if stop is None:
        return server
    try:
        stop.wait()
    finally:
        _stop(server)
    return server
