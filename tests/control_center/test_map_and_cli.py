"""Web-map helpers that need no browser, and the command line's defaults."""

from __future__ import annotations

import numpy as np
import pytest

from control_center.__main__ import build_parser
from control_center.center import with_default_listen
from control_center.floorplan import equipment_colour, hex_colour, legend_html, triangulate
from control_center.webmap import UNVISITED, VISIT_FADE, VISITED, visit_colour
from shared.facility import load_facility
from shared.transport import TransportConfig, transport_from_args


def area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))


@pytest.mark.parametrize("clockwise", [False, True])
def test_triangulate_an_l_shape(clockwise):
    l_shape = [(0, 0), (4, 0), (4, 1), (1, 1), (1, 3), (0, 3)]  # area 4 + 2 = 6
    if clockwise:
        l_shape.reverse()
    pts = np.array(l_shape, float)
    tris = triangulate(l_shape)
    assert tris.shape == (4, 3)
    assert sum(area(pts[t]) for t in tris) == pytest.approx(6.0)


def test_visit_colour_fades_from_green_to_grey():
    assert visit_colour(100.0, None) == UNVISITED
    assert visit_colour(100.0, 100.0) == VISITED
    half = visit_colour(100.0 + VISIT_FADE / 2, 100.0)
    assert half not in (VISITED, UNVISITED)
    assert visit_colour(100.0 + 2 * VISIT_FADE, 100.0) == UNVISITED


def test_legend_lists_what_the_plant_has():
    facility = load_facility("default")
    html = legend_html(facility)
    for kind in {e.kind for e in facility.equipment}:
        assert kind.replace("_", " ") in html
        assert hex_colour(equipment_colour(kind)) in html
    assert "thermal oil" in html and "chemical storage" in html


def test_cli_defaults_run_a_router_on_7447():
    parser, commands = build_parser()
    assert "run" in commands
    args = parser.parse_args(["run"])
    assert (args.ui_host, args.ui_port, args.headless, args.sync) == ("127.0.0.1", 8080, False, False)
    assert args.mode == "router"
    transport = with_default_listen(transport_from_args(args))
    assert transport.listen == ("tcp/127.0.0.1:7447",)
    # Endpoints given, or another mode: nothing is added.
    assert with_default_listen(TransportConfig(mode="router", connect=("tcp/10.0.0.1:7447",))).listen == ()
    assert with_default_listen(TransportConfig(mode="peer")).listen == ()
