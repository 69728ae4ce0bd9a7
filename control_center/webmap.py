"""The operator's web map: the plant, the robots, their paths and the patrol's progress.

The control center's loop hands the map a `FleetSnapshot` each tick (`WebMap.show`, which only
swaps a reference); a render thread draws the scene at most `max_rate` times a second, pushing
to viser only the scene nodes whose content changed, and the alerts as soon as they change. Viser serves the page and the websocket on its own
threads, so a slow browser never slows the tick loop.

Alerts are pulled (`WebMap.watch_alerts` names the `AlertsView` source): the render thread
asks for the view at least every frame period, and at once when told `alerts_changed`, so an
alert reaches the browsers as soon as it is stored rather than at the next tick. The Alerts
panel lists them, unresolved, unacknowledged and most severe first, each with its evidence,
operator and note inputs, an Acknowledge and a Resolve incident button; hazard markers on the
plant sit at each unresolved incident, sized by severity, coloured by hazard and labelled
ESCALATED when escalated. A robot held by a goal (perimeter, dispatch, dock) has a marker in
its colour on its goal point, labelled with the goal's kind. Viser's GUI state is the server's,
so every connected browser sees the same panel, and an acknowledgement or resolution made
anywhere (another browser, the CLI) shows in all of them.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import viser

from control_center.alerts import AckResult, AlertsView, AlertView
from control_center.cameras import Thumbnail
from control_center.floorplan import (
    CheckpointMarker,
    Rgb,
    add_floor_plan,
    hot_stretch,
    legend_html,
    yaw_to_wxyz,
)
from control_center.snapshot import FleetSnapshot, IntruderView, RobotView
from control_center.store import IncidentRow
from shared.facility import Facility
from shared.messages import GoalTask

log = logging.getLogger(__name__)

ROBOT_COLOURS: tuple[Rgb, ...] = (
    (0, 200, 255), (255, 64, 129), (118, 255, 3), (255, 214, 0), (213, 0, 249),
    (255, 145, 0), (29, 233, 182), (255, 255, 255),
)
UNVISITED: Rgb = (110, 116, 126)
VISITED: Rgb = (34, 197, 94)
VISIT_FADE = 180.0
"""Fleet seconds over which a visited checkpoint fades from green back to grey."""
_FADE_STEPS = 12  # colour quantisation: a marker is re-sent at most this often per fade
ROBOT_HEIGHT = 1.32
PANEL_WIDTH = 560
PATH_RATE = 2.0
"""Most path updates per robot per second."""
ROBOT_RADIUS = 0.3
HAZARD_COLOURS: dict[str, Rgb] = {
    "fire": (255, 59, 48), "smoke": (160, 160, 170), "thermal": (255, 149, 0),
    "intruder": (175, 82, 222), "fall": (255, 204, 0), "other": (90, 200, 250),
}
TIMELINE_EMPTY = "_No open incidents._"
TIMELINE_INCIDENTS = 5
"""Most incidents the timeline shows, most recently updated first."""
EVIDENCE_WIDTH = 240
"""Pixels: evidence images are scaled down to this width for the panel."""
ALERTS_GAP = 0.05
"""Seconds between two alert-panel updates at least: an alert storm costs the map 20 views a
second, not one per alert; a lone alert goes out at once."""
SCENE_AFTER_PANEL = 0.03
"""Seconds the scene waits after a panel update, so that the two reach the browser in separate
websocket frames: viser's client applies a frame of GUI messages as it arrives, but one that
also holds scene nodes only at its next 3D frame (hundreds of ms with software WebGL)."""
GOAL_RADIUS = 0.45
NO_CAMERA = "none"
"""The camera choice that watches no robot."""
INTRUDER_HEIGHT = 1.7
PREDICTED_COLOUR: Rgb = (232, 190, 255)
"""An intruder's predicted path: a light shade of its trail's colour."""
OperatorCallback = Callable[[str, str, str], AckResult]
"""(alert or incident id, operator, note) -> the outcome."""


@dataclass
class _AlertRow:
    folder: viser.GuiFolderHandle
    text: viser.GuiMarkdownHandle
    operator: viser.GuiInputHandle
    note: viser.GuiInputHandle
    button: viser.GuiButtonHandle
    resolve: viser.GuiButtonHandle
    error: viser.GuiMarkdownHandle
    images: list[viser.GuiImageHandle]
    content: str = ""
    done: tuple[bool, bool] = (False, False)
    """(acknowledged, resolved) as shown."""


@dataclass
class _HazardNodes:
    disc: viser.MeshHandle
    label: viser.LabelHandle
    key: tuple = ()
    pipe: viser.LineSegmentsHandle | None = None
    """A hot spot's stretch of its pipe, drawn over the pipe."""

    def remove(self) -> None:
        for handle in (self.disc, self.label, self.pipe):
            if handle is not None:
                handle.remove()


@dataclass
class _CameraPanel:
    choice: viser.GuiDropdownHandle
    image: viser.GuiImageHandle
    caption: viser.GuiMarkdownHandle
    source: Callable[[], Thumbnail | None] | None = None
    shown: Thumbnail | None = None


@dataclass
class _IntruderNodes:
    trail: viser.LineSegmentsHandle
    predicted: viser.LineSegmentsHandle
    marker: viser.MeshHandle
    label: viser.LabelHandle
    key: tuple = ()

    def remove(self) -> None:
        for handle in (self.trail, self.predicted, self.marker, self.label):
            handle.remove()


@dataclass
class _RobotNodes:
    frame: viser.FrameHandle
    label: viser.LabelHandle
    path: viser.LineSegmentsHandle
    pose: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    path_points: tuple[tuple[float, float], ...] = ()
    path_sent: float = -math.inf
    text: str = ""
    goal: tuple[viser.MeshHandle, viser.LabelHandle] | None = None
    goal_key: tuple = ()


@dataclass
class _WebMapState:
    server: viser.ViserServer
    markers: dict[str, CheckpointMarker]
    status: viser.GuiMarkdownHandle
    summary: viser.GuiMarkdownHandle
    robots: dict[str, _RobotNodes] = field(default_factory=dict)
    robot_colours: dict[str, Rgb] = field(default_factory=dict)
    marker_colours: dict[str, Rgb] = field(default_factory=dict)
    pending: FleetSnapshot | None = None
    shown: FleetSnapshot | None = None
    wake: threading.Event = field(default_factory=threading.Event)
    stop: threading.Event = field(default_factory=threading.Event)
    thread: threading.Thread | None = None
    alerts_folder: viser.GuiFolderHandle | None = None
    alerts_summary: viser.GuiMarkdownHandle | None = None
    timeline: viser.GuiMarkdownHandle | None = None
    alert_rows: dict[str, _AlertRow] = field(default_factory=dict)
    hazards: dict[str, _HazardNodes] = field(default_factory=dict)
    intruders: dict[str, _IntruderNodes] = field(default_factory=dict)
    camera: _CameraPanel | None = None
    alerts_source: Callable[[], AlertsView] | None = None
    alerts_dirty: bool = False
    shown_alerts: AlertsView | None = None
    hazards_shown: AlertsView | None = None
    on_ack: OperatorCallback | None = None
    on_resolve: OperatorCallback | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)


class WebMap:
    """A viser server showing the facility and the fleet.

    Args:
        facility: the plant to draw.
        host: interface to serve on.
        port: TCP port to serve on.
        max_rate: most scene updates per second.
    """

    def __init__(self, facility: Facility, *, host: str = "127.0.0.1", port: int = 8080,
                 max_rate: float = 10.0) -> None:
        self._facility = facility
        self._period = 1.0 / max_rate
        # Viser prints its own banner even when not verbose; the control center prints the URL.
        with contextlib.redirect_stdout(io.StringIO()):
            server = viser.ViserServer(host=host, port=port, label="SafeGuard Fleet", verbose=False)
        server.gui.configure_theme(dark_mode=True, control_width="large", show_logo=False,
                                   show_share_button=False, brand_color=(0, 170, 230))
        # Docked, the panel never covers the plant and the table has room for its columns.
        server.gui.main_panel.dock_right()
        server.gui.main_panel.set_width(PANEL_WIDTH)
        server.scene.configure_default_lights(cast_shadow=False)
        self._place_camera(server)
        markers = add_floor_plan(server.scene, facility)
        with server.gui.add_folder("Fleet"):
            summary = server.gui.add_markdown("Waiting for robots...")
            status = server.gui.add_markdown("")
        with server.gui.add_folder("Alerts") as alerts_folder:
            alerts_summary = server.gui.add_markdown("_No alerts._")
        with server.gui.add_folder("Incident timeline"):
            timeline = server.gui.add_markdown(TIMELINE_EMPTY)
        with server.gui.add_folder("Robot camera", expand_by_default=False):
            camera = _CameraPanel(
                server.gui.add_dropdown("Robot", (NO_CAMERA,), initial_value=NO_CAMERA,
                                        hint="watch one robot's camera (only then is it sent here)"),
                server.gui.add_image(np.zeros((2, 2, 3), np.uint8), format="jpeg", visible=False),
                server.gui.add_markdown(""))
        with server.gui.add_folder("Legend", expand_by_default=True):
            server.gui.add_html(legend_html(facility))
        self._state = _WebMapState(server, markers, status, summary, alerts_folder=alerts_folder,
                                   alerts_summary=alerts_summary, timeline=timeline, camera=camera)
        self._state.thread = threading.Thread(target=self._render_loop, name="webmap", daemon=True)
        self._state.thread.start()

    @property
    def url(self) -> str:
        """The map's address, e.g. http://127.0.0.1:8080."""
        s = self._state.server
        return f"http://{s.get_host()}:{s.get_port()}"

    def show(self, snapshot: FleetSnapshot) -> None:
        """Hand over the latest snapshot; returns at once, the render thread draws it."""
        self._state.pending = snapshot
        self._state.wake.set()

    def watch_alerts(self, source: Callable[[], AlertsView]) -> None:
        """Show the alerts and incidents `source()` returns (it is called from the render
        thread; return the same object while nothing changed)."""
        self._state.alerts_source = source
        self.alerts_changed()

    def alerts_changed(self) -> None:
        """The alerts' view changed: show it now (thread-safe, returns at once)."""
        self._state.alerts_dirty = True
        self._state.wake.set()

    def watch_camera(self, source: Callable[[], Thumbnail | None],
                     on_select: Callable[[str | None], None]) -> None:
        """Show `source()`'s thumbnail (from the render thread) and call `on_select(robot id or
        None)` when an operator picks a robot's camera (shared by every open browser)."""
        panel = self._state.camera
        assert panel is not None
        panel.source = source

        @panel.choice.on_update
        def _(_event: viser.GuiEvent) -> None:
            value = panel.choice.value
            if value not in panel.choice.options:  # a browser may send anything
                log.warning("camera choice %r is no robot on the map: ignored", value)
                return
            on_select(None if value == NO_CAMERA else value)

    def on_acknowledge(self, callback: OperatorCallback) -> None:
        """Call `callback(alert_id, operator, note)` when an operator clicks Acknowledge."""
        self._state.on_ack = callback

    def on_resolve(self, callback: OperatorCallback) -> None:
        """Call `callback(incident_id, operator, note)` when an operator clicks Resolve incident."""
        self._state.on_resolve = callback

    def close(self) -> None:
        """Stop rendering and shut the viser server down."""
        self._state.stop.set()
        self._state.wake.set()
        if self._state.thread is not None:
            self._state.thread.join(timeout=1.0)
        self._state.server.stop()

    def _place_camera(self, server: viser.ViserServer) -> None:
        xmin, ymin, xmax, ymax = self._facility.bounds
        cx, cy, span = (xmin + xmax) / 2, (ymin + ymax) / 2, max(xmax - xmin, ymax - ymin)
        # High and a little south of centre: reads like a floor plan yet keeps heights visible.
        server.initial_camera.position = (cx, cy - 0.28 * span, 0.72 * span)
        server.initial_camera.look_at = (cx, cy + 0.01 * span, 0.0)
        server.initial_camera.up = (0.0, 0.0, 1.0)

    # ------------------------------------------------------------- render thread

    def _render_loop(self) -> None:
        # Alerts go out as soon as they change (an operator waits for them), at most every
        # ALERTS_GAP; the scene at most `max_rate` times a second (it changes every tick).
        st = self._state
        next_scene = next_alerts = 0.0
        while not st.stop.is_set():
            st.wake.wait(timeout=self._until_due(next_scene, next_alerts))
            st.wake.clear()
            if st.stop.is_set():
                continue
            try:
                now = time.monotonic()
                if st.alerts_source is not None and now >= next_alerts:
                    st.alerts_dirty = False
                    alerts = st.alerts_source()
                    if alerts is not st.shown_alerts:
                        self._render_alerts(alerts)
                        st.shown_alerts, next_alerts = alerts, now + ALERTS_GAP
                        next_scene = max(next_scene, now + SCENE_AFTER_PANEL)
                snapshot, now = st.pending, time.monotonic()
                if now >= next_scene and (snapshot is not st.shown or st.shown_alerts is not st.hazards_shown):
                    if snapshot is not None:
                        self._render(snapshot)
                    if st.shown_alerts is not None:
                        self._render_hazards(st.shown_alerts)
                    # On a fixed beat (not `now + period`): a wake-up's lateness must not add up.
                    st.shown, st.hazards_shown = snapshot, st.shown_alerts
                    next_scene = max(next_scene + self._period, now)
            except (RuntimeError, ValueError) as exc:  # a closing server, a bad value
                log.warning("web map update failed: %s", exc)
                next_scene = time.monotonic() + self._period  # not again at once

    def _until_due(self, next_scene: float, next_alerts: float) -> float:
        """Seconds to sleep: until what is waiting may be drawn, else a period. Sleeping a
        whole period past a snapshot that came just before `next_scene` would halve the rate."""
        st = self._state
        due = []
        if st.alerts_dirty and st.alerts_source is not None:
            due.append(next_alerts)
        if st.pending is not st.shown or st.shown_alerts is not st.hazards_shown:
            due.append(next_scene)
        return max(0.0, min(due) - time.monotonic()) if due else self._period

    def _render(self, snap: FleetSnapshot) -> None:
        st = self._state
        with st.server.atomic():
            live = {v.state.robot_id for v in snap.robots}
            for gone in sorted(set(st.robots) - live):
                nodes = st.robots.pop(gone)
                nodes.frame.remove()
                nodes.path.remove()
                self._render_goal(gone, nodes, None)
            for view in snap.robots:
                self._render_robot(view)
            self._render_intruders(snap.intruders)
            for cp_id, marker in st.markers.items():
                colour = visit_colour(snap.stamp, snap.last_visits.get(cp_id))
                if st.marker_colours.get(cp_id) != colour:
                    marker.disc.color = colour
                    st.marker_colours[cp_id] = colour
        summary = _summary_markdown(snap, len(st.markers))
        if st.summary.content != summary:
            st.summary.content = summary
        table = _status_markdown(snap)
        if st.status.content != table:
            st.status.content = table
        if st.camera is not None:
            self._render_camera(st.camera, snap)

    def _render_camera(self, panel: _CameraPanel, snap: FleetSnapshot) -> None:
        chosen = panel.choice.value
        live = [v.state.robot_id for v in snap.robots]
        # The robot watched stays a choice after it drops out, so the pick is not reset.
        options = (NO_CAMERA, *live, *([chosen] if chosen != NO_CAMERA and chosen not in live else []))
        if tuple(panel.choice.options) != options:
            panel.choice.options = options
        thumb = panel.source() if panel.source is not None else None
        showing = chosen != NO_CAMERA and thumb is not None and thumb.robot_id == chosen
        if showing and thumb is not panel.shown:
            panel.image.image = thumb.rgb
            panel.shown = thumb
        if panel.image.visible != showing:
            panel.image.visible = showing
        caption = ("" if chosen == NO_CAMERA else f"{chosen} · frame at {_when(thumb.stamp)}" if showing
                   else f"_Waiting for {chosen}'s camera..._")
        if panel.caption.content != caption:
            panel.caption.content = caption

    def _render_robot(self, view: RobotView) -> None:
        st, s = self._state, view.state
        nodes = st.robots.get(s.robot_id)
        if nodes is None:
            # A robot keeps its colour for the whole session, even when others come and go.
            colour = st.robot_colours.setdefault(
                s.robot_id, ROBOT_COLOURS[len(st.robot_colours) % len(ROBOT_COLOURS)])
            nodes = st.robots[s.robot_id] = self._add_robot(s.robot_id, colour)
        pose = (round(s.pose.x, 2), round(s.pose.y, 2), round(s.pose.yaw, 2))
        if pose != nodes.pose:
            nodes.frame.position = (pose[0], pose[1], 0.0)
            nodes.frame.wxyz = yaw_to_wxyz(pose[2])
            nodes.pose = pose
        path = tuple((round(x, 2), round(y, 2)) for x, y in view.path)
        # Paths change with every re-plan: send them at PATH_RATE.
        if path != nodes.path_points and time.monotonic() - nodes.path_sent >= 1.0 / PATH_RATE:
            nodes.path_sent = time.monotonic()
            if len(path) >= 2:
                nodes.path.points = _segments(path, z=0.08)
            nodes.path.visible = len(path) >= 2
            nodes.path_points = path
        text = f"{s.robot_id} · {s.mode}"
        if text != nodes.text:
            nodes.label.text = text
            nodes.text = text
        self._render_goal(s.robot_id, nodes, view.goal)

    def _render_intruders(self, intruders: tuple[IntruderView, ...]) -> None:
        st = self._state
        for gone in sorted(set(st.intruders) - {i.zone for i in intruders}):
            st.intruders.pop(gone).remove()
        for view in intruders:
            nodes = st.intruders.get(view.zone) or self._add_intruder(view.zone)
            st.intruders[view.zone] = nodes
            key = (view.trail[-1], len(view.trail), view.predicted)
            if key == nodes.key:
                continue
            nodes.key = key
            x, y = view.trail[-1]
            nodes.marker.position = (x, y, INTRUDER_HEIGHT / 2)
            nodes.label.position = (x, y, INTRUDER_HEIGHT + 0.4)
            nodes.trail.points, nodes.trail.visible = _segments(view.trail), len(view.trail) >= 2
            ahead = (view.trail[-1], *view.predicted)
            nodes.predicted.points, nodes.predicted.visible = _segments(ahead), len(ahead) >= 2

    def _add_intruder(self, zone: str) -> _IntruderNodes:
        scene, colour = self._state.server.scene, HAZARD_COLOURS["intruder"]
        root = f"/intruders/{zone}"
        empty = np.zeros((1, 2, 3), np.float32)
        return _IntruderNodes(
            trail=scene.add_line_segments(f"{root}/trail", empty, colour, thickness=0.25, visible=False),
            predicted=scene.add_line_segments(f"{root}/predicted", empty, PREDICTED_COLOUR, thickness=0.25,
                                              visible=False),
            marker=scene.add_cylinder(f"{root}/marker", radius=0.35, height=INTRUDER_HEIGHT, color=colour,
                                      cast_shadow=False),
            label=scene.add_label(f"{root}/label", f"intruder · {zone}", anchor="bottom-center",
                                  font_screen_scale=1.0))

    def _render_goal(self, robot_id: str, nodes: _RobotNodes, goal: GoalTask | None) -> None:
        key = () if goal is None else (goal.task_id, goal.kind, goal.goal)
        if key == nodes.goal_key:
            return
        if nodes.goal is not None:
            for handle in nodes.goal:
                handle.remove()
            nodes.goal = None
        nodes.goal_key = key
        if goal is None:
            return
        scene, (x, y) = self._state.server.scene, goal.goal
        colour = self._state.robot_colours.get(robot_id, ROBOT_COLOURS[0])
        root = f"/goals/{robot_id}"
        marker = scene.add_cylinder(f"{root}/marker", radius=GOAL_RADIUS, height=0.5, color=colour, opacity=0.85,
                                    position=(x, y, 0.25), cast_shadow=False)
        label = scene.add_label(f"{root}/label", goal_text(robot_id, goal), position=(x, y, 1.0),
                                anchor="bottom-center", font_screen_scale=0.9)
        nodes.goal = (marker, label)

    def _add_robot(self, robot_id: str, colour: Rgb) -> _RobotNodes:
        scene = self._state.server.scene
        root = f"/robots/{robot_id}"
        frame = scene.add_frame(root, show_axes=False)
        scene.add_cylinder(f"{root}/body", radius=ROBOT_RADIUS, height=ROBOT_HEIGHT, color=colour,
                           position=(0, 0, ROBOT_HEIGHT / 2), cast_shadow=False)
        # The body alone is a few pixels across at plant scale: a halo and a heading arrow
        # make each robot findable at a glance.
        scene.add_cylinder(f"{root}/halo", radius=1.4, height=0.04, color=colour, opacity=0.6,
                           position=(0, 0, 0.03), cast_shadow=False)
        scene.add_arrows(f"{root}/heading", np.array([[[0.0, 0.0, 0.15], [1.9, 0.0, 0.15]]]), colour,
                         shaft_radius=0.12, head_radius=0.35, head_length=0.6)
        label = scene.add_label(f"{root}/label", robot_id, position=(0, 0, ROBOT_HEIGHT + 0.4),
                                anchor="bottom-center", font_screen_scale=1.0)
        path = scene.add_line_segments(f"/paths/{robot_id}", np.zeros((1, 2, 3), np.float32),
                                       colour, thickness=0.2, visible=False)
        return _RobotNodes(frame, label, path)


    # ------------------------------------------------------------- alerts

    def _render_alerts(self, view: AlertsView) -> None:
        st = self._state
        with st.lock, st.server.atomic():
            shown = {a.alert_id for a in view.alerts}
            for gone in sorted(set(st.alert_rows) - shown):
                st.alert_rows.pop(gone).folder.remove()
            for order, alert in enumerate(view.alerts):
                row = st.alert_rows.get(alert.alert_id)
                if row is None:
                    row = st.alert_rows[alert.alert_id] = self._add_alert_row(alert)
                row.folder.order = 10 + order
                content = _alert_markdown(alert)
                if content != row.content:
                    row.text.content = content
                    row.content = content
                done = (bool(alert.acknowledged_by), bool(alert.resolved_by))
                if done != row.done:
                    row.button.disabled = any(done)
                    row.resolve.disabled = row.operator.disabled = row.note.disabled = done[1]
                    if any(done):
                        row.error.content = ""
                    row.done = done
            open_count = sum(1 for a in view.alerts if not a.acknowledged_by and not a.resolved_by)
            escalated = sum(1 for i in view.incidents if i.status == "escalated")
            summary = (f"**{len(view.alerts)}** alerts, **{open_count}** unacknowledged, "
                       f"**{len(view.incidents)}** open incidents"
                       + (f", **{escalated} ESCALATED**" if escalated else "")) if view.alerts else "_No alerts._"
            if st.alerts_summary is not None and st.alerts_summary.content != summary:
                st.alerts_summary.content = summary
            timeline = timeline_markdown(view)
            if st.timeline is not None and st.timeline.content != timeline:
                st.timeline.content = timeline

    def _render_hazards(self, view: AlertsView) -> None:
        st = self._state
        with st.server.atomic():
            live = {i.incident_id for i in view.incidents}
            for gone in sorted(set(st.hazards) - live):
                st.hazards.pop(gone).remove()
            for inc in view.incidents:
                self._render_hazard(inc)

    def _add_alert_row(self, alert: AlertView) -> _AlertRow:
        gui = self._state.server.gui
        assert self._state.alerts_folder is not None
        with self._state.alerts_folder, gui.add_folder(f"{alert.hazard.upper()} · {alert.alert_id}") as folder:
            text = gui.add_markdown("")
            images = []
            for jpeg in (alert.rgb_jpeg, alert.thermal_jpeg):
                pixels = _decode_jpeg(jpeg)
                if pixels is not None:
                    images.append(gui.add_image(pixels, format="jpeg"))
            operator = gui.add_text("Operator", "", hint="your name, required to acknowledge or resolve")
            note = gui.add_text("Note", "")
            button = gui.add_button("Acknowledge", color="red")
            resolve = gui.add_button("Resolve incident", color="green")
            error = gui.add_markdown("")
        row = _AlertRow(folder, text, operator, note, button, resolve, error, images)
        alert_id, incident_id = alert.alert_id, alert.incident_id

        @button.on_click
        def _(event: viser.GuiEvent) -> None:
            self._operator_clicked(row, event, "acknowledge", alert_id, self._state.on_ack)

        @resolve.on_click
        def _(event: viser.GuiEvent) -> None:
            self._operator_clicked(row, event, "resolve", incident_id, self._state.on_resolve)

        return row

    def _operator_clicked(self, row: _AlertRow, event: viser.GuiEvent, verb: str, target: str,
                          callback: OperatorCallback | None) -> None:
        operator, note = row.operator.value.strip(), row.note.value
        if not operator:
            row.error.content = f"**Error:** type your operator name before you {verb}."
            if event.client is not None:
                event.client.add_notification("Not done", "Type your operator name first.",
                                              color="red", auto_close_seconds=5.0)
            return
        if callback is None:
            row.error.content = f"**Error:** {verb} is not available."
            return
        result = callback(target, operator, note)
        # The view that follows at once shows who did it; an error stays until the next click.
        row.error.content = "" if result.ok else f"**Error:** {result.message}"

    def _render_hazard(self, inc: IncidentRow) -> None:
        st = self._state
        key = (inc.position, round(inc.severity, 2), inc.status, inc.hazard)
        nodes = st.hazards.get(inc.incident_id)
        if nodes is not None and nodes.key == key:
            return
        if nodes is not None:
            nodes.remove()
        x, y, _z = inc.position
        colour = HAZARD_COLOURS.get(inc.hazard, HAZARD_COLOURS["other"])
        root = f"/hazards/{inc.incident_id}"
        disc = st.server.scene.add_cylinder(f"{root}/disc", radius=hazard_radius(inc.severity), height=0.06,
                                            color=colour, opacity=0.75, position=(x, y, 0.05),
                                            cast_shadow=False)
        label = st.server.scene.add_label(f"{root}/label", hazard_label(inc), position=(x, y, 2.2),
                                          anchor="bottom-center", font_screen_scale=1.0)
        stretch = hot_stretch(self._facility, (x, y)) if inc.hazard == "thermal" else None
        pipe = None if stretch is None or len(stretch) < 2 else st.server.scene.add_line_segments(
            f"{root}/pipe", np.stack([stretch[:-1], stretch[1:]], axis=1).astype(np.float32), colour,
            thickness=0.45)
        st.hazards[inc.incident_id] = _HazardNodes(disc, label, key, pipe)


def _segments(points: tuple[tuple[float, float], ...], z: float = 0.1) -> np.ndarray:
    """(N-1, 2, 3) line segments through planar points at height z (one dummy if N < 2)."""
    pts = np.array([(x, y, z) for x, y in points], np.float32).reshape(-1, 3)
    return np.stack([pts[:-1], pts[1:]], axis=1) if len(pts) >= 2 else np.zeros((1, 2, 3), np.float32)


def hazard_radius(severity: float) -> float:
    """Metres: a hazard marker's radius grows with severity."""
    return 0.8 + 2.2 * max(0.0, min(1.0, severity))


def hazard_label(inc: IncidentRow) -> str:
    text = f"{inc.hazard} {inc.severity:.0%} · {inc.incident_id}"
    if inc.status == "escalated":
        text = f"ESCALATED · {text}"
    elif inc.status == "acknowledged":
        text += f" · ack {inc.acknowledged_by}"
    return text


def goal_text(robot_id: str, goal: GoalTask) -> str:
    """A goal marker's label: whose goal and its kind."""
    return f"{robot_id} · {goal.kind} goal"


def _alert_markdown(a: AlertView) -> str:
    stage = f" · stage {a.stage}" if a.stage else ""
    if a.resolved_by:
        status = f"**resolved by {a.resolved_by}**"
    elif a.acknowledged_by:
        status = f"**acknowledged by {a.acknowledged_by}**"
    elif a.status == "escalated":
        status = "**ESCALATED** (unacknowledged)"
    else:
        status = f"**{a.status}**"
    summary = a.summary.replace("|", "/") or "_no summary_"
    return (f"**{a.hazard}** · severity {a.severity:.0%}{stage} · robot **{a.robot_id}** · {_when(a.stamp)}  \n"
            f"{summary}  \nincident {a.incident_id} · {status}")


def _when(stamp: float) -> str:
    # Sync runs stamp simulation seconds, real time Unix time.
    return f"{stamp:.1f} s (sim)" if stamp < 1e8 else time.strftime("%H:%M:%S", time.localtime(stamp))


def timeline_markdown(view: AlertsView) -> str:
    """The open incidents' timelines as markdown, most recently updated incident first."""
    incidents = sorted(view.incidents, key=lambda i: (-i.updated, i.incident_id))[:TIMELINE_INCIDENTS]
    if not incidents:
        return TIMELINE_EMPTY
    blocks = []
    for inc in incidents:
        lines = [f"**{inc.incident_id}** · {inc.hazard} · {inc.status}"]
        lines += [f"- {_when(e.stamp)} · {e.text.replace('|', '/')}" for e in view.timelines.get(inc.incident_id, ())]
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


def _decode_jpeg(data: bytes) -> np.ndarray | None:
    """Pixels of a JPEG scaled to EVIDENCE_WIDTH, or None if empty or undecodable."""
    if not data:
        return None
    try:
        from PIL import Image  # viser depends on it

        with Image.open(io.BytesIO(data)) as im:
            im = im.convert("RGB")
            if im.width > EVIDENCE_WIDTH:
                im = im.resize((EVIDENCE_WIDTH, max(1, round(im.height * EVIDENCE_WIDTH / im.width))))
            return np.asarray(im)
    except (OSError, ValueError) as exc:
        log.info("evidence image not shown: %s", exc)
        return None


def visit_colour(now: float, visited: float | None) -> Rgb:
    """A checkpoint marker's colour at fleet time `now`, given its last visit (None: never)."""
    if visited is None:
        return UNVISITED
    # Fresh visits are green, fading linearly to grey as the checkpoint goes unchecked.
    step = min(_FADE_STEPS, max(0, int((now - visited) / VISIT_FADE * _FADE_STEPS)))
    t = step / _FADE_STEPS
    return tuple(round(v + (u - v) * t) for v, u in zip(VISITED, UNVISITED, strict=True))  # type: ignore[return-value]


def _clock(snap: FleetSnapshot) -> str:
    if snap.sim_time:
        return f"{snap.stamp:.1f} s (sim)"
    return time.strftime("%H:%M:%S", time.localtime(snap.stamp))


def _summary_markdown(snap: FleetSnapshot, checkpoints: int) -> str:
    visited = len(snap.last_visits)
    return (f"**Fleet time** {_clock(snap)} &nbsp; **Robots** {len(snap.robots)} &nbsp; "
            f"**Checkpoints visited** {visited}/{checkpoints}")


def _age(seconds: float) -> str:
    return "now" if seconds < 1.0 else f"{int(seconds)} s ago"


def _status_markdown(snap: FleetSnapshot) -> str:
    if not snap.robots:
        return "_No live robots._"
    rows = ["| id | mode | task | goal | battery | last seen |", "|---|---|---|---|---|---|"]
    for v in snap.robots:
        s = v.state
        task = s.task_id or "—"
        if v.assigned_task and s.task_id != v.assigned_task:
            task += " (assigning)"
        goal = (f"{v.goal.kind} at ({v.goal.goal[0]:.1f}, {v.goal.goal[1]:.1f})" if v.goal
                else s.goal_checkpoint or "—")
        rows.append(f"| **{s.robot_id}** | {s.mode} | {task} | {goal} | "
                    f"{s.battery:.0%} | {_age(snap.stamp - v.last_seen)} |")
    return "\n".join(rows)
