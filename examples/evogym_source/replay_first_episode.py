"""Whether the simulators agree, apart from chaos: the first episode's commands of a bag recorded
with evogym_source.py (the agent's random-action warm-up) replayed on our simulator with
`softmanip sim rollout --actions`, and each step's reward compared with EvoGym's from the bag.

    usage: .venv-peers/bin/python replay_first_episode.py BAG_DIR [TASK BODY]
"""

import glob
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

ROOT = Path(__file__).resolve().parents[2]


def main(bag, task="Pusher-v0", body="pusher_bot"):
    commands, outcomes = {}, {}
    with open(glob.glob(f"{bag}/*.mcap")[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(topics=["/robot/command", "/step/outcome"]):
            if channel.topic == "/robot/command":
                commands.setdefault(msg.step, list(msg.targets))
            else:
                outcomes.setdefault(msg.step, (msg.reward, msg.terminated or msg.truncated))
    end = min(step for step, (_, done) in outcomes.items() if done)
    with tempfile.TemporaryDirectory() as tmp:
        actions, rollout = Path(tmp) / "actions.json", Path(tmp) / "rollout.json"
        actions.write_text(json.dumps({"actions": [commands[s] for s in range(end + 1)]}))
        subprocess.run([str(ROOT / "target/release/softmanip"), "sim", "rollout", "--task", task, "--body", body,
                        "--actions", str(actions), "--out", str(rollout)], check=True, capture_output=True)
        ours = json.loads(rollout.read_text())["reward"]
    theirs = [outcomes[s][0] for s in range(end + 1)]
    gaps = [abs(a - b) for a, b in zip(ours, theirs)]
    print(json.dumps({
        "episode_steps": end + 1,
        "first_step_apart_by_1e-9": next((k for k, g in enumerate(gaps) if g > 1e-9), None),
        "max_gap_first_100_steps": max(gaps[:100]),
        "max_gap": max(gaps),
        "return_evogym": sum(theirs),
        "return_ours": sum(ours),
    }))


if __name__ == "__main__":
    main(*sys.argv[1:])
