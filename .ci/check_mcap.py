"""Reads a secmpc log with the official mcap Python reader and checks its content.

Usage: python3 .ci/check_mcap.py LOG.mcap
"""
import json
import sys

from mcap.reader import make_reader

EXPECTED = {
    "/tf": "foxglove.FrameTransforms",
    "/scene": "foxglove.SceneUpdate",
    "/plan": "foxglove.SceneUpdate",
    "/secmpc/cycle": "secmpc.Cycle",
    "/secmpc/joints": "secmpc.Joints",
}


def main(path: str) -> None:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert channels == EXPECTED, f"channels {channels}"
        counts = {summary.channels[i].topic: n for i, n in summary.statistics.channel_message_counts.items()}
        assert counts["/secmpc/cycle"] > 50, counts
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert "hash" in meta["secmpc"], meta
        names = [a.name for a in reader.iter_attachments()]
        assert "program.json" in names, names
        phases = set()
        outcomes = []
        for _, channel, message in reader.iter_messages(topics=["/secmpc/cycle"]):
            cycle = json.loads(message.data)
            phases.add(cycle["phase_name"])
            if cycle["outcome"] is not None:
                outcomes.append(cycle["outcome"])
        assert len(phases) >= 2, phases
        # The last cycle, and only it, carries the run's outcome.
        assert outcomes == [{"success": True, "reason": None}], outcomes
    print(f"{path}: {sum(counts.values())} messages on {len(channels)} channels, phases {sorted(phases)}")


if __name__ == "__main__":
    main(sys.argv[1])
