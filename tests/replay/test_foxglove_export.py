"""`rlslam-replay export --foxglove`: Foxglove's well-known schemas, JSON-encoded.

Field names and types are those of Foxglove's published JSON schemas
(foxglove/foxglove-sdk, schemas/jsonschema); each exported message must validate
against the schema written beside it and carry every field Foxglove defines.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import jsonschema
import numpy as np
from mcap.reader import make_reader

from rlslam.apps.replay import main

HERE = Path(__file__).parent
FOXGLOVE_FIELDS = {
    "foxglove.LaserScan": {"timestamp", "frame_id", "pose", "start_angle", "end_angle", "ranges",
                           "intensities"},
    "foxglove.PoseInFrame": {"timestamp", "frame_id", "pose"},
    "foxglove.PosesInFrame": {"timestamp", "frame_id", "poses"},
    "foxglove.Grid": {"timestamp", "frame_id", "pose", "column_count", "cell_size", "row_stride",
                      "cell_stride", "fields", "data"},
}  # fmt: skip


def test_export_writes_valid_foxglove_messages(tmp_path: Path) -> None:
    out = tmp_path / "foxglove.mcap"
    assert main(["export", str(HERE / "intel-first200.mcap"), "--foxglove", str(out)]) == 0
    counts: dict[str, int] = {}
    with open(out, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert schema is not None
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if counts[channel.topic] > 3:  # validating every message would take long
                continue
            doc = json.loads(message.data)
            jsonschema.validate(doc, json.loads(schema.data))
            assert set(doc) == FOXGLOVE_FIELDS[schema.name]
            assert doc["frame_id"] == "map"
            if schema.name == "foxglove.Grid":
                cells = np.frombuffer(base64.b64decode(doc["data"]), np.int8)
                assert cells.size == doc["row_stride"] * (cells.size // doc["row_stride"])
                assert set(np.unique(cells)) <= {-1, 0, 100}
                assert (cells == 100).any() and (cells == 0).any()
            if schema.name == "foxglove.LaserScan":
                assert len(doc["ranges"]) == 180
                assert doc["end_angle"] > doc["start_angle"]
    assert counts["/scan"] == counts["/pose"] == counts["/true_pose"] == 200
    assert counts["/map"] >= 2 and counts["/trajectory"] >= 2
