"""Every setting has one home: the config models (``clearway.config``).

The pure functions take config-owned settings as explicit arguments without defaults of their own,
the dataclasses that mirror a config section read their defaults from it, and the checks of a
setting live in the config model (stages do not re-check).
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

from clearway import config as C
from clearway.depth import forward_path, fusion
from clearway.detect import nms
from clearway.detect.base import DetectorOptions
from clearway.errors import ConfigError
from clearway.grid import direction, projection, smoothing
from clearway.io.outputs import OutputsStage
from clearway.reasoning import engine, hazard, nearfield, zones
from clearway.speech.policy import AnnouncementGate, VoicePolicy
from clearway.stereo import distance, obstacles
from clearway.web.controls import WebSettings

# function -> {parameter: "section.field"} for every parameter whose value a config field owns
OWNED = [
    (zones.zone_of, {"left": "reasoning.zone_left", "right": "reasoning.zone_right"}),
    (zones.tier_from_nearness, {"near": "reasoning.near", "far": "reasoning.far"}),
    (zones.tier_from_metres, {"near_m": "reasoning.near_m", "far_m": "reasoning.far_m"}),
    (hazard.seed_ground_check, {"threshold": "reasoning.hazard_threshold", "stride": "reasoning.hazard_stride"}),
    (hazard.ground_plane_check, {"threshold": "reasoning.plane_threshold", "stride": "reasoning.hazard_stride"}),
    (hazard.ground_check, {"method": "reasoning.hazard", "threshold": "reasoning.hazard_threshold",
                           "stride": "reasoning.hazard_stride", "plane_threshold": "reasoning.plane_threshold"}),
    (nearfield.nearfield_check, {"range_m": "reasoning.nearfield_range_m", "share": "reasoning.nearfield_share",
                                 "rows": "reasoning.nearfield_rows", "zone_left": "reasoning.zone_left",
                                 "zone_right": "reasoning.zone_right"}),
    (nearfield.near_shares, {"range_m": "reasoning.nearfield_range_m", "rows": "reasoning.nearfield_rows",
                             "zone_left": "reasoning.zone_left", "zone_right": "reasoning.zone_right"}),
    (engine.DecisionStabiliser, {"dwell_s": "reasoning.dwell_s", "clear_dwell_s": "reasoning.clear_dwell_s"}),
    (direction.decide_direction, {"near_rows": "grid.direction_rows", "corridor": "grid.direction_corridor",
                                  "forward_cost": "grid.direction_forward_cost",
                                  "stop_cost": "grid.direction_stop_cost"}),
    (smoothing.TemporalSmoother, {"rows": "grid.rows", "cols": "grid.cols", "n": "grid.smoothing_n"}),
    (projection.project_boxes, {"rows": "grid.rows", "cols": "grid.cols", "min_overlap": "grid.min_overlap"}),
    (projection.project_score_map, {"rows": "grid.rows", "cols": "grid.cols", "threshold": "grid.score_threshold",
                                    "reduce": "grid.score_reduce"}),
    (projection.project_dense, {"rows": "grid.rows", "cols": "grid.cols", "threshold": "grid.dense_threshold",
                                "mode": "grid.dense_mode", "share": "grid.dense_share"}),
    (fusion.rasterize_detections, {"dilate": "fusion.dilate"}),
    (fusion.depth_likelihood, {"clip": "fusion.clip_low", "mode": "fusion.clip_mode"}),
    (fusion.fuse, {"tau_u": "fusion.tau_u", "clip": "fusion.clip_low", "clip_mode": "fusion.clip_mode",
                   "blur": "fusion.blur", "half_resolution": "fusion.half_resolution"}),
    (forward_path.classify, {"tau_nav": "fusion.tau_nav", "tau_conf": "fusion.tau_conf"}),
    (forward_path.decide_forward, {"tau_nav": "fusion.tau_nav", "tau_conf": "fusion.tau_conf"}),
    (nms.nms, {"iou": "detector.iou", "max_det": "detector.max_det"}),
    (nms.decode_yolo, {"conf": "detector.conf", "iou": "detector.iou", "max_det": "detector.max_det"}),
    (distance.object_distances, {"shrink": "stereo.box_shrink", "min_valid_px": "stereo.min_valid_px"}),
    (distance.box_disparities, {"shrink": "stereo.box_shrink"}),
    (distance.box_disparity_spread, {"shrink": "stereo.box_shrink"}),
    (obstacles.obstacle_map, {"min_height_m": "stereo.obstacle_min_height_m",
                              "max_height_m": "stereo.obstacle_max_height_m"}),
]


def _field(path: str):
    section, name = path.split(".")
    model = type(getattr(C.Config(), section))
    assert name in model.model_fields, f"{path} is not a config field"
    return model, name


@pytest.mark.parametrize("func,params", OWNED, ids=[f.__qualname__ for f, _ in OWNED])
def test_config_owned_parameters_have_no_default_of_their_own(func, params):
    sig = inspect.signature(func)
    for name, owner in params.items():
        _field(owner)
        assert name in sig.parameters, f"{func.__qualname__} has no parameter {name}"
        assert sig.parameters[name].default is inspect.Parameter.empty, (
            f"{func.__qualname__}({name}=...) repeats the default of {owner}: take it from the config")


# modules whose functions must not repeat a config field's default as a literal default of a parameter
# of the same name (the table above names the parameters that are spelled differently)
SCANNED = {
    "reasoning": ("reasoning/zones.py", "reasoning/hazard.py", "reasoning/nearfield.py", "reasoning/engine.py",
                  "reasoning/messages.py"),
    "grid": ("grid/projection.py", "grid/direction.py", "grid/smoothing.py"),
    "fusion": ("depth/fusion.py", "depth/forward_path.py"),
    "detector": ("detect/nms.py", "detect/yolo.py", "detect/factory.py"),
    "depth": ("depth/estimator.py", "depth/normalise.py"),
    "geometry": ("geometry/position.py", "geometry/horizon.py"),
    "camera": ("geometry/corridor.py",),
    "output": ("io/annotate.py",),
    "web": ("web/live.py",),
    "stereo": ("stereo/distance.py", "stereo/obstacles.py", "stereo/rectify.py", "stereo/disparity.py"),
    "source": ("io/sources.py",),
    "pipeline": ("io/runner.py", "bridges/mavlink.py"),
    "speech": ("speech/worker.py", "speech/backends.py"),
    "bridges": ("bridges/encoded.py", "bridges/mavlink.py"),
}


def _same(literal, default) -> bool:
    if literal is None:  # "not given / off" is not a repeated setting value
        return False
    if isinstance(default, (list, tuple)) and isinstance(literal, tuple):
        return tuple(default) == literal
    return type(literal) is type(default) and literal == default


@pytest.mark.parametrize("section", sorted(SCANNED))
def test_no_literal_default_shadows_a_config_field(section):
    model = type(getattr(C.Config(), section))
    defaults = {name: C.field_default(model, name) for name in model.model_fields}
    root = Path(C.__file__).parent
    found = []
    for rel in SCANNED[section]:
        tree = ast.parse((root / rel).read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            args = node.args
            positional = args.posonlyargs + args.args
            pairs = list(zip(positional[len(positional) - len(args.defaults):], args.defaults))
            pairs += [(a, d) for a, d in zip(args.kwonlyargs, args.kw_defaults) if d is not None]
            found += [f"{rel}:{node.lineno} {node.name}({a.arg}={ast.unparse(d)})" for a, d in pairs
                      if a.arg in defaults and isinstance(d, (ast.Constant, ast.Tuple))
                      and _same(ast.literal_eval(d), defaults[a.arg])]
    assert not found, f"literal defaults of {section} config fields outside the config: {found}"


@pytest.mark.parametrize("obj,attr,owner", [
    (DetectorOptions(), "conf", "detector.conf"), (DetectorOptions(), "iou", "detector.iou"),
    (DetectorOptions(), "max_det", "detector.max_det"), (DetectorOptions(), "dilate", "detector.dilate"),
    (WebSettings(), "conf", "detector.conf"), (WebSettings(), "rows", "grid.rows"),
    (WebSettings(), "cols", "grid.cols"),
    (WebSettings(), "smoothing_n", "grid.smoothing_n"), (WebSettings(), "skip", "source.skip"),
    (WebSettings(), "target_width", "source.target_width"), (WebSettings(), "speech_backend", "speech.backend"),
    (WebSettings(), "repeat_delay_s", "speech.repeat_delay_s"),
    (VoicePolicy(), "repeat_delay_s", "speech.repeat_delay_s"),
    (VoicePolicy(), "similarity_threshold", "speech.similarity"),
    (VoicePolicy(), "interrupt_critical", "speech.interrupt_critical"), (AnnouncementGate(), "hold_s", "speech.hold_s"),
    (AnnouncementGate(), "clear_hold_s", "speech.clear_hold_s"),
    (AnnouncementGate(), "reminder_s", "speech.reminder_s"),
])
def test_mirrors_of_a_section_read_its_defaults(obj, attr, owner):
    assert getattr(obj, attr) == C.field_default(*_field(owner))


def test_mirror_defaults_follow_the_config_model(monkeypatch):
    """The mirrors read the field's default (not a copy of the number): the fail-safe grid of the
    outputs stage takes the grid size from GridConfig."""
    monkeypatch.setattr(C.GridConfig.model_fields["rows"], "default", 3)
    assert OutputsStage().grid_shape == (3, C.field_default(C.GridConfig, "cols"))


def test_option_checks_are_the_config_models():
    for bad in ({"conf": 1.5}, {"iou": -0.1}, {"max_det": 0}, {"dilate": -1.0}):
        (key,) = bad
        with pytest.raises(ConfigError, match=f"detector.{key}"):
            DetectorOptions(**bad)
        with pytest.raises(ConfigError, match=f"detector.{key}"):
            C.load_config(overrides={"detector": bad})


@pytest.mark.parametrize("bad,key", [({"clip_low": 0.9}, "clip_low"), ({"blur": 4}, "blur")])
def test_fusion_settings_are_checked_when_the_config_is_loaded(bad, key):
    """A fusion setting the stage cannot use is refused by the config itself (not only when the stage
    is built), so ``clearway run --set`` and the web app report it at once."""
    with pytest.raises(ConfigError, match=f"fusion.{key}"):
        C.load_config(overrides={"fusion": bad})


def test_serial_link_default_rate_is_the_configs():
    from clearway.io.outputs import SerialSink

    default = inspect.signature(SerialSink).parameters["baudrate"].default
    assert default == C.field_default(C.OutputConfig, "baudrate")


def test_pipeline_concurrency_default_is_the_configs():
    from clearway.pipeline import Pipeline

    default = inspect.signature(Pipeline).parameters["concurrent"].default
    assert default == C.field_default(C.PipelineConfig, "concurrent")


def test_the_mavlink_senders_defaults_are_the_configs():
    """``MavlinkBridge`` used on its own (the Python API) behaves as ``clearway run --mavlink``: its
    staleness limit is the pipeline's (it once said 1.0 s against the pipeline's 0.5 s)."""
    pytest.importorskip("pymavlink")
    from clearway.bridges.mavlink import MavlinkBridge

    sig = inspect.signature(MavlinkBridge.__init__).parameters
    owners = {"rate_hz": "bridges.mavlink_rate_hz", "min_distance_m": "bridges.mavlink_min_distance_m",
              "system_id": "bridges.mavlink_system_id", "component_id": "bridges.mavlink_component_id",
              "fail_safe": "bridges.mavlink_fail_safe", "baud": "bridges.mavlink_baud",
              "stale_after_s": "pipeline.stale_after_s"}
    for name, owner in owners.items():
        assert sig[name].default == C.field_default(*_field(owner)), f"MavlinkBridge({name}=...) is not {owner}"
