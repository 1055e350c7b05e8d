"""Reads a run folder's TensorBoard event files with TensorBoard's own loader (what `tensorboard
--logdir` uses) and prints, as JSON, every scalar series and text summary it ends up showing:
{"scalars": {tag: [[step, value], ...]}, "texts": {tag: [markdown, ...]}, "files": N}.

    usage: python read_tensorboard.py RUN_DIR
"""

import json
import sys

from tensorboard.backend.event_processing import event_accumulator


def main(run_dir):
    acc = event_accumulator.EventAccumulator(
        run_dir,
        size_guidance={event_accumulator.SCALARS: 0, event_accumulator.TENSORS: 0},
        purge_orphaned_data=True,
    )
    acc.Reload()
    tags = acc.Tags()
    scalars = {t: [[e.step, e.value] for e in acc.Scalars(t)] for t in tags["scalars"]}
    texts = {
        t: [e.tensor_proto.string_val[0].decode() for e in acc.Tensors(t)] for t in tags["tensors"]
    }
    files = len(list(event_accumulator.io_wrapper.GetLogdirSubdirectories(run_dir)))
    json.dump({"scalars": scalars, "texts": texts, "subdirectories": files}, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
