"""Helpers of the bridge tests: frames with known content, an MCAP reader, the rosbags decoder."""

from __future__ import annotations

import numpy as np

from clearway.types import Action, Decision, Detections, Frame, FrameResult, HazardWarning, ObstacleGrid, Severity

NAMES = {0: "person", 2: "car"}


def make_result(index: int = 0, t: float = 0.0, *, width: int = 640, height: int = 480) -> FrameResult:
    """A frame with two boxes (one at 4 m, one unknown), a grid with distances, a decision and a warning."""
    img = np.zeros((height, width, 3), np.uint8)
    img[:, : width // 2] = (40, 80, 160)
    dets = Detections([[100, 120, 220, 420], [400, 200, 520, 300]], [0.9, 0.55], [0, 2], NAMES,
                      track_id=[7, -1], distance_m=[4.0, np.nan])
    occ = np.zeros((6, 8), bool)
    occ[3:6, 1:3] = True  # the person: columns 1-2
    occ[2:4, 5:7] = True  # the car: columns 5-6, distance unknown
    near = np.full((6, 8), np.nan, np.float32)
    near[3:6, 1:3] = 4.0
    near[5, 2] = 3.5
    return FrameResult(
        frame=Frame(img, index, t), detections=dets, grid=ObstacleGrid(occ, near),
        decision=Decision(Action.SLIGHT_RIGHT, "Person ahead left. Move right.", ("person 4.0 m",),
                          Severity.WARNING, "collision"),
        warnings=[HazardWarning("collision", "warning", "person at 4.0 m", object_index=0, track_id=7,
                                distance_m=4.0, ttc_s=2.0)],
    )


def read_mcap(path, validate: bool = True):
    """``(summary, [(channel, schema, message_record, decoded)])`` read with CRC validation."""
    from mcap.reader import NonSeekingReader, make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as fh:
        if validate:  # the whole data section: record structure, chunk and data CRCs
            for _ in NonSeekingReader(fh, validate_crcs=True).iter_messages():
                pass
            fh.seek(0)
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        out = [(c, s, m, d) for s, c, m, d in reader.iter_decoded_messages(log_time_order=False)]
    return summary, out


def rosbags_decoder(schemas):
    """A rosbags typestore with every schema of an MCAP file registered from its embedded ``ros2msg`` text."""
    from clearway.bridges.cdr import typestore

    return typestore((schema.name, schema.data.decode()) for schema in schemas)
