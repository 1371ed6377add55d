"""The player node's parameter table."""

from typing import Tuple

from particle_sim.ros.spec import Spec

SPECS: Tuple[Spec, ...] = (
    Spec('bag', str, '', "Bag directory to play (the folder holding metadata.yaml); '' "
         'takes the bag from the command line (player BAG).', read_only=True,
         allow_empty=True),
    Spec('rate', float, 1.0, 'Playback speed factor (2.0 plays twice as fast).',
         lo=0.01, hi=100.0),
    Spec('loop', bool, False, 'Start over at the end of the bag.'),
    Spec('start_offset', float, 0.0, 'Skip this much of the beginning of the bag '
         '(also on every loop).', lo=0.0, hi=1e9, units='s', read_only=True),
    Spec('topics', 'string[]', [], "Play only these topics (recorded names, e.g. "
         "/particles/segments); [] plays all.", read_only=True, name_kind='topic'),
    Spec('wait_for_subscribers', int, 0, 'Before playing, wait until every played '
         'volatile topic has at least this many subscribers (0: start at once).', lo=0,
         hi=1000, read_only=True),
    Spec('skip_corrupt', bool, False, 'Skip a chunk whose CRC or structure is damaged (each '
         'is reported) and play the rest; off: stop there. Either way the exit status is 1 '
         '(also: player --skip-corrupt).', read_only=True),
)
