"""Schema 1.1's LiDAR columns: a 1.0 file (written before them) still reads, with them null."""

from __future__ import annotations

import json

import pyarrow.parquet as pq

from llmrg_data.schema import METADATA_KEY, SCHEMA_VERSION, read_table
from methods.scripted import write_test_data


def test_a_schema_1_0_file_reads_with_null_lidar_columns(tmp_path):
    path = write_test_data(tmp_path, n_rows=3, images=False)
    table = pq.read_table(path)
    meta = json.loads(table.schema.metadata[METADATA_KEY])
    meta["schema_version"] = "1.0"
    old = table.drop_columns(["lidar_path", "lidar_to_camera"])
    old = old.replace_schema_metadata({**old.schema.metadata, METADATA_KEY: json.dumps(meta).encode()})
    pq.write_table(old, tmp_path / "old.parquet")
    read, provenance = read_table(tmp_path / "old.parquet")
    assert provenance["schema_version"] == "1.0" and SCHEMA_VERSION == "1.2"
    assert read.column("lidar_path").null_count == 3 and read.column("lidar_to_camera").null_count == 3
    assert read.to_pylist()[0]["lidar_to_camera"] is None
