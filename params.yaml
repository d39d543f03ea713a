# The embedded default profile: a synthetic AOT tree, sized so that the whole pipeline (every variant) runs on a
# 2-core CPU machine in well under an hour. profiles/paper.yaml records the paper's protocol.

download:
  source: synthetic        # synthetic | s3 | local
  out: data/raw
  synthetic:
    seed: 7
    parts: [part1, part2]
    flights: 24            # in all parts together
    seconds: 30            # per flight, at 10 Hz
