"""
Who else writes on a node's topics: checks of the ROS graph's publishers. Pure Python.

No frames here: this looks at the graph, not at motion. The rclpy glue
(ros/reporting.py: TopicWatcher) reads once a second the type of every publisher on the watched
topics and hands them to TopicWatch.update with the time; TopicWatch says what is wrong,
which lines to log (a warning when a problem appears or changes, repeated every period while
it lasts, an info when it is gone) and what to count in /diagnostics.

Two kinds of rule: a topic that must have at most n publishers (a second driver on
wheel_commands, a second sim on wheel_states: their messages interleave), and a topic whose
publishers must have one type (a TwistStamped publisher on a Twist cmd_vel: DDS never
connects the two, and both sides stay silent).
"""

from dataclasses import dataclass

from mecanum_base.core.stamps import NS_PER_S


@dataclass(frozen=True)
class Rule:
    """One watched topic: at most max_publishers (0: any), of expected_type ('' : any)."""

    topic: str               # as the node names it: the key in /diagnostics
    shown: str = ''          # as the graph names it (namespace, remapping): in log lines
    max_publishers: int = 0
    expected_type: str = ''  # 'geometry_msgs/msg/Twist'
    hint: str = ''           # what to do about it, appended to the warning

    def problem(self, types):
        """Return the warning for these publisher types (one per publisher), or None."""
        name = self.shown or self.topic
        if self.expected_type:
            wrong = sorted({t for t in types if t != self.expected_type})
            if wrong:
                n = sum(1 for t in types if t != self.expected_type)
                return ('%s: %d publisher%s of %s, but this node takes %s: DDS does not '
                        'connect them, nothing they send arrives%s'
                        % (name, n, _s(n), ', '.join(wrong), self.expected_type,
                           self._hint()))
        if self.max_publishers and len(types) > self.max_publishers:
            return ('%s: %d publishers, expected at most %d: their messages interleave%s'
                    % (name, len(types), self.max_publishers, self._hint()))
        return None

    def values(self, types):
        """Return the counts this rule adds to /diagnostics."""
        out = {self.topic + '.publishers': len(types)}
        if self.expected_type:
            out[self.topic + '.wrong_type_publishers'] = sum(
                1 for t in types if t != self.expected_type)
        return out

    def _hint(self):
        return '; ' + self.hint if self.hint else ''


def _s(n):
    return '' if n == 1 else 's'


class TopicWatch:
    """The state of the watched topics; update() is given the graph and the time [ns]."""

    def __init__(self, rules, period_ns=10 * NS_PER_S):
        self.rules = list(rules)
        self.period_ns = period_ns
        self.values = {}
        self.problems = {}       # topic -> warning text, for the topics with a problem now
        self.detections = 0      # problems that appeared (or changed) so far
        self._logged_ns = {}     # topic -> when its warning was last logged

    def update(self, now_ns, types_by_topic):
        """
        Take the publishers' types of each watched topic {topic: [type, ...]} at now_ns.

        Returns the lines to log now, as (level, text) with level 'warn' or 'info'.
        """
        lines = []
        self.values = {}
        for rule in self.rules:
            types = list(types_by_topic.get(rule.topic, ()))
            self.values.update(rule.values(types))
            text, before = rule.problem(types), self.problems.get(rule.topic)
            if text is None:
                if before is not None:
                    del self.problems[rule.topic]
                    self._logged_ns.pop(rule.topic, None)
                    lines.append(('info', '%s: fixed, %d publisher%s now'
                                  % (rule.shown or rule.topic, len(types), _s(len(types)))))
                continue
            self.problems[rule.topic] = text
            if text != before:
                self.detections += 1
            last = self._logged_ns.get(rule.topic)
            if text != before or last is None or now_ns - last >= self.period_ns:
                self._logged_ns[rule.topic] = now_ns
                lines.append(('warn', text))
        self.values['topic_problems'] = len(self.problems)
        self.values['topic_problems_seen'] = self.detections
        return lines

    @property
    def message(self):
        """One line for the diagnostic status: the problems, or 'ok'."""
        return '; '.join(self.problems[r.topic] for r in self.rules
                         if r.topic in self.problems) or 'ok'
