"""Small stand-ins shared by tests of different folders."""

#: A scenario whose run takes as long as its ``T`` says (one mode, U1, h = 1 ms, no dwell
#: knowledge): ``LONG_SCENARIO.format(T="2000")`` is 2,000,000 steps, long enough to be
#: interrupted or refused. Format it with ``T``.
LONG_SCENARIO = """
[plant]
D = 0.1
x0 = [1.0, -1.0]
[[plant.modes]]
A = [[0.0, 1.0], [0.0, 0.0]]
B = [[0.0], [1.0]]
[design]
poles = [-2.0, -3.0]
[controller]
type = "U1"
use_dwell_time = false
[signal]
instants = [0.0]
modes = [1]
[simulation]
h = 0.001
T = {T}
"""


class RecordingBar:
    """A stand-in for ``tqdm.tqdm`` that records every bar made, its total after each
    update and how far it got. Reset ``RecordingBar.made = []`` before use."""

    made: list = []

    def __init__(self, total=None, **kw):
        self.total, self.n, self.totals = total, 0, [total]
        RecordingBar.made.append(self)

    def update(self, k=1):
        self.n += k
        self.totals.append(self.total)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False
