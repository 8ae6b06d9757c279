"""What a recording lost (mecanum_base.io.bag): counted from numbers and stamps, exactly."""

from hypothesis import given, strategies as st
from mecanum_base.io.bag import Recording, RunClock, Sequences, StampGaps, TopicCount


def _streams(lengths, drops):
    """Return what each publisher's 1..n leaves when the numbers in drops[i] are lost."""
    return [[s for s in range(1, n + 1) if s not in drop] for n, drop in zip(lengths, drops)]


@st.composite
def publishers(draw, most=4):
    """Several publishers: what each wrote (1..n), what arrived, and an arrival order."""
    k = draw(st.integers(1, most))
    lengths = [draw(st.integers(1, 60)) for _ in range(k)]
    drops = [draw(st.sets(st.integers(1, n))) for n in lengths]
    received = _streams(lengths, drops)
    order = draw(st.permutations([i for i, r in enumerate(received) for _ in r]))
    return lengths, received, order


def _interleave(received, order):
    """Return the messages as they arrive: (publisher, number), each in its order."""
    at = [0] * len(received)
    out = []
    for i in order:
        out.append((i, received[i][at[i]]))
        at[i] += 1
    return out


@given(publishers())
def test_keyed_publishers_every_missing_number_is_counted(case):
    lengths, received, order = case
    seq = Sequences()
    for i, s in _interleave(received, order):
        seq.add(s, key=('publisher', i))
    # after the last number that came: lost on the way; before the first: before matched
    assert seq.lost + seq.before_match == sum(r[-1] - len(r) for r in received if r)
    assert seq.before_match == sum(r[0] - 1 for r in received if r)


@given(st.integers(1, 500), st.sets(st.integers(1, 500)))
def test_one_publisher_without_a_key_is_exact(n, drops):
    (received,) = _streams([n], [drops])
    seq = Sequences()
    for s in received:
        seq.add(s)
    if received:
        assert seq.before_match == received[0] - 1
        assert seq.lost == received[-1] - received[0] + 1 - len(received)


def test_publishers_without_a_key_told_apart_by_their_numbers():
    """Two publishers far apart in their numbers (one started long after): each its own."""
    seq = Sequences()
    for s in [100, 1, 101, 2, 104, 3, 105, 5]:  # 102, 103 and 4 lost
        seq.add(s)
    assert (seq.lost, seq.before_match) == (3, 99)


def test_a_restarted_publisher_starts_again():
    seq = Sequences()
    for s in [1, 2, 3, 1, 2, 4]:  # the node restarted after 3; then 3 lost
        seq.add(s, key='driver')
    assert (seq.lost, seq.before_match) == (1, 0)
    seq.restart()
    seq.add(7, key='driver')  # a new run: its publisher's first six before matched
    assert (seq.lost, seq.before_match) == (1, 6)


@given(st.integers(2, 400), st.sets(st.integers(1, 400)),
       st.sampled_from([10_000_000, 2_500_000, 1_000_000_000 // 3]))
def test_the_gaps_in_a_periodic_topics_stamps(n, drops, period):
    drops = {d for d in drops if 1 < d < n}  # the first and last came: what is between
    gaps = StampGaps()
    for k in range(1, n + 1):
        if k not in drops:
            gaps.add(round(k * period))
    if n - len(drops) - 1 > 2 * len(drops):  # most intervals one period: the median is one
        assert gaps.lost == len(drops)


def test_stamps_that_repeat_or_go_back_are_no_gap():
    gaps = StampGaps()
    for t in [10, 20, 20, 30, 25, 40, 60]:  # 50 lost
        gaps.add(t)
    assert gaps.lost == 1


def test_the_run_clock_at_reception():
    clock = RunClock()
    assert clock.at(5) == 0  # no /clock yet: no time
    clock.add(100, 1_000)
    clock.add(300, 3_000)
    clock.add(200, 2_000)  # taken late, placed by its reception
    assert [clock.at(t) for t in (99, 100, 199, 250, 300, 10**9)] == [
        0, 1_000, 1_000, 2_000, 3_000, 3_000]
    clock.forget_before(250)
    assert [clock.at(t) for t in (250, 301)] == [2_000, 3_000]


def test_the_recording_says_what_it_lost():
    r = Recording('run.mcap', {'/a/wheel_states': TopicCount(written=90, lost=10),
                               '/diagnostics': TopicCount(written=5, left_out=2)})
    assert (r.count, r.lost, r.left_out) == (95, 10, 2)
    assert r.describe() == ('recorded run.mcap (95 messages; lost 10: /a/wheel_states 10; 2 '
                            'that came before a run clock had started left out)')
    assert r.custom_data() == {
        'mecanum_base.lost': '10', 'mecanum_base.left_out': '2',
        'mecanum_base.lost_undiscovered': '0',
        'mecanum_base.lost./a/wheel_states': '10', 'mecanum_base.lost./diagnostics': '0',
        'mecanum_base.left_out./diagnostics': '2'}
    assert 'none lost' in Recording('x.mcap', {'/t': TopicCount(written=1)}).describe()


def test_what_was_sent_before_the_recorder_listened_is_told_apart():
    """A run recorded from after its start: lost, but not on the way (the demo's idle start)."""
    r = Recording('run.mcap', {'/a/ground_truth': TopicCount(written=90, lost=1579,
                                                             undiscovered=1577)})
    assert r.describe() == (
        'recorded run.mcap (90 messages; lost 1579 (1577 of them sent before the recorder had '
        'discovered their publisher, 2 on the way): /a/ground_truth 1579; 0 that came before '
        'a run clock had started left out)')
    assert r.custom_data()['mecanum_base.lost_undiscovered'] == '1577'
