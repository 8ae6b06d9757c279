"""
A law written once over arrays, run as numpy arrays, as plain floats, or as generated code.

A physical law (the ESC's PI step, the SE(2) pose step, a body model's step) is written
once, as a function of arrays whose last axis is the robot axis (a single base is N = 1),
with arithmetic, comparisons and the namespace `xp` it is given: ARRAYS for numpy arrays,
FLOATS for plain Python floats (one value), and physics.kernel's trace, which records the
function's operations on one base and writes them out as plain-float Python (the fast form
of N = 1: numpy's cost per call is larger than the arithmetic on four wheels).

What a law may use, so that every namespace runs it alike:
- arithmetic (+ - * / %, unary -, abs) and comparisons on arrays and Python floats;
  `&`, `|`, `~` on the comparisons' results;
- xp.cos, xp.sin, xp.maximum, xp.minimum (elementwise), xp.stack, xp.concat (along the
  first axis), xp.zeros_like;
  xp.where(condition, if_true,
  if_false) with the branches as functions (on floats only the branch taken is computed:
  sin(t)/t at t = 0 is never divided), xp.where_any (where any row of the condition holds);
  xp.all_rows, xp.any_rows (& or | of the rows, in order); xp.sum_rows (a sum over an axis
  in order: a[0] + a[1] + ...);
- flags that select a form, tested with xp.flag (whether any base of the arrays needs
  that form): in the code written for one base a flag is a constant, not a value.
"""

import math
import re
from types import SimpleNamespace

import numpy as np


class Arrays:
    """The namespace of a law on numpy arrays (the robot axis last)."""

    cos = staticmethod(np.cos)
    sin = staticmethod(np.sin)
    maximum = staticmethod(np.maximum)
    minimum = staticmethod(np.minimum)

    stack = staticmethod(np.stack)

    @staticmethod
    def zeros_like(a):
        """Zeros shaped as a."""
        return np.zeros(a.shape)

    @staticmethod
    def flag(f):
        """Whether a flag holds for any base (a form that some base of the batch needs)."""
        return f if f.__class__ is bool else bool(f.any())

    @staticmethod
    def fixed(condition):
        """Whether the condition is one Python bool (a flag), not an array of them."""
        return isinstance(condition, (bool, np.bool_))

    @classmethod
    def where(cls, condition, if_true, if_false):
        """Elementwise if_true() where condition, else if_false(): both are computed."""
        if condition.__class__ is bool or cls.fixed(condition):
            return if_true() if condition else if_false()
        if not condition.any():
            return if_false()
        if condition.all():
            return if_true()
        with np.errstate(invalid='ignore', divide='ignore', over='ignore'):
            return np.where(condition, if_true(), if_false())

    @classmethod
    def where_any(cls, condition, if_true, if_false):
        """where(any_rows(condition), if_true, if_false), cheaper where no base has any."""
        if not condition.any():
            return if_false()
        return cls.where(cls.any_rows(condition), if_true, if_false)

    @staticmethod
    def all_rows(a):
        """a[0] & a[1] & ... (the rows of a, in order)."""
        return np.logical_and.reduce(a, axis=0)

    @staticmethod
    def any_rows(a):
        """a[0] | a[1] | ... (the rows of a, in order)."""
        return np.logical_or.reduce(a, axis=0)

    @staticmethod
    def concat(arrays):
        """Join the arrays one after the other along the first axis (np.concatenate)."""
        return np.concatenate(arrays)

    @staticmethod
    def sum_rows(a, axis=0):
        """
        Sum a along an axis (not the last, the robot axis) in order: a[0] + a[1] + ...

        numpy's add.reduce over an outer axis of a C-ordered array adds in order, a slice at
        a time; over a single column (one base) it may sum pairwise, so that one is written
        out.
        """
        if a.shape[-1] > 1 and a.flags.c_contiguous:
            return np.add.reduce(a, axis=axis)
        a = np.moveaxis(a, axis, 0)
        out = a[0] + a[1]
        for term in a[2:]:
            out = out + term
        return out


class Floats(Arrays):
    """The namespace of a law on plain Python floats (one value, no robot axis)."""

    cos = staticmethod(math.cos)
    sin = staticmethod(math.sin)
    maximum = staticmethod(max)
    minimum = staticmethod(min)
    flag = staticmethod(bool)

    @staticmethod
    def where(condition, if_true, if_false):
        """if_true() if condition else if_false(): only the branch taken is computed."""
        return if_true() if condition else if_false()

    @classmethod
    def where_any(cls, condition, if_true, if_false):
        """where(any_rows(condition), if_true, if_false)."""
        return cls.where(cls.any_rows(condition), if_true, if_false)

    @staticmethod
    def all_rows(a):
        """a[0] & a[1] & ... (in order)."""
        out = a[0]
        for row in a[1:]:
            out = out & row
        return out

    @staticmethod
    def any_rows(a):
        """a[0] | a[1] | ... (in order)."""
        out = a[0]
        for row in a[1:]:
            out = out | row
        return out


ARRAYS = Arrays()
FLOATS = Floats()


# The fast form for one base: the law traced, written out as plain floats ----------------
#
# A law written once over arrays (the robot axis last) steps a fleet as numpy arrays. For
# one base (N = 1) numpy's cost per call (about a microsecond, some 40 float operations) is
# larger than the arithmetic on four wheels, so the same function is run once on symbols
# (TRACE): every operation it makes on each element is recorded in its order and written
# out as Python source over plain floats, one local variable per value, with the loop over
# the steps around it (compile_steps). That code makes the same floating-point operations
# in the same order as the arrays do on each column (sums in order, the same math.sin and
# math.cos as np.sin and np.cos give on this machine), so a base alone gets bit for bit
# what it gets in a fleet (test_fleet holds it). The numpy form stays the definition and
# the tests' oracle; the generated code is its transcript (the function's `source`).

class _Recording:
    """The operations recorded, as lines of Python over named floats (each value once)."""

    def __init__(self, indent=2):
        self.lines = []
        self.indent = indent   # 2: inside the function and its loop
        self.count = 0
        self.known = [{}]      # expression -> its symbol, in each block entered

    def name(self):
        self.count += 1
        return 'v%d' % self.count

    def value(self, expr):
        """Record an expression under a new name (or find it recorded); return its symbol."""
        for known in self.known:
            if expr in known:
                return known[expr]
        sym = self.known[-1][expr] = Sym(self.name())
        self.emit('%s = %s' % (sym.name, expr))
        return sym

    def emit(self, line):
        self.lines.append('    ' * self.indent + line)

    def enter(self, line):
        """Start a block (an if or an else): what is recorded in it stays in it."""
        self.emit(line)
        self.indent += 1
        self.known.append({})

    def leave(self):
        self.indent -= 1
        self.known.pop()


_RECORDING = [None]  # the recording under way


def _name(x):
    """Return the code of a value: a symbol's name, or a literal."""
    if isinstance(x, np.ndarray) and x.shape == ():
        x = x[()]
    if isinstance(x, Sym):
        return x.name
    if isinstance(x, (bool, np.bool_)):
        return repr(bool(x))
    x = float(x)
    if not math.isfinite(x):
        raise ValueError('a law with a non-finite literal (%r): pass it as a constant' % x)
    return repr(x)


def _op(template):
    def method(self, *others):
        return _RECORDING[0].value(template % ((self.name,) + tuple(map(_name, others))))
    return method


def _rop(template):
    def method(self, other):
        return _RECORDING[0].value(template % (_name(other), self.name))
    return method


class Sym:
    """One float (or bool) of a law being traced: its name in the code written."""

    __slots__ = ('name',)

    def __init__(self, name):
        self.name = name

    __neg__, __abs__, __invert__ = _op('-%s'), _op('abs(%s)'), _op('not %s')
    cos, sin = _op('cos(%s)'), _op('sin(%s)')

    def __bool__(self):
        raise TypeError('a traced value has no truth value here: the law needs xp.where')


# the binary operators, and the reflected ones where the other side may be a float
for _dunder, _symbol in (('add', '+'), ('sub', '-'), ('mul', '*'), ('truediv', '/'),
                         ('mod', '%'), ('and', '&'), ('or', '|'), ('lt', '<'),
                         ('le', '<='), ('gt', '>'), ('ge', '>=')):
    setattr(Sym, '__%s__' % _dunder, _op('%%s %s %%s' % _symbol.replace('%', '%%')))
    setattr(Sym, '__r%s__' % _dunder, _rop('%%s %s %%s' % _symbol.replace('%', '%%')))


def _compare(ufunc):
    def method(self, other):
        return ufunc(self, other, dtype=object).view(Traced)
    return method


class Traced(np.ndarray):
    """An object array of Sym: numpy's elementwise operations call the symbols' own."""

    __lt__, __le__ = _compare(np.less), _compare(np.less_equal)
    __gt__, __ge__ = _compare(np.greater), _compare(np.greater_equal)


def _symbols(prefix, shape):
    a = np.empty(shape, dtype=object)
    for k, index in enumerate(np.ndindex(*shape)):
        a[index] = Sym('%s_%d' % (prefix, k))
    return a.view(Traced)


def _elementwise(template):
    def f(a, b):
        return _RECORDING[0].value(template % (_name(a), _name(b)))
    u = np.frompyfunc(f, 2, 1)
    return lambda a, b: _traced(u(a, b))


def _unary(function):
    u = np.frompyfunc(lambda a: getattr(a, function.__name__)() if isinstance(a, Sym)
                      else function(a), 1, 1)
    return lambda a: _traced(u(a))


def _traced(a):
    """Return an array of symbols as Traced (numpy calls their operators), a scalar as is."""
    return a.view(Traced) if isinstance(a, np.ndarray) and a.shape else (
        a[()] if isinstance(a, np.ndarray) else a)


class _Trace(Floats):
    """The namespace of a law being traced: elementwise, on arrays of symbols."""

    cos = staticmethod(_unary(math.cos))   # a literal's folded
    sin = staticmethod(_unary(math.sin))
    maximum = staticmethod(_elementwise('max(%s, %s)'))   # numpy's maximum when no NaN
    minimum = staticmethod(_elementwise('min(%s, %s)'))

    @staticmethod
    def stack(arrays):
        """np.stack, of symbols."""
        return np.stack([np.asarray(a, dtype=object) for a in arrays]).view(Traced)

    @staticmethod
    def concat(arrays):
        """np.concatenate, of symbols."""
        return np.concatenate([np.asarray(a, dtype=object) for a in arrays]).view(Traced)

    @staticmethod
    def zeros_like(a):
        """Zeros shaped as a: literals, folded into the code."""
        return np.full(np.shape(a), 0.0, dtype=object).view(Traced)

    @staticmethod
    def where(condition, if_true, if_false):
        """if_true() if condition else if_false(), written as an if: one base's condition."""
        if Arrays.fixed(condition):
            return if_true() if condition else if_false()
        recording = _RECORDING[0]
        cond = np.asarray(condition, dtype=object).reshape(-1)
        if cond.size != 1:
            raise ValueError('xp.where in a traced law: one condition per base (shape %s)'
                             % (np.shape(condition),))
        if not isinstance(cond[0], Sym):  # known as the law is traced
            return if_true() if cond[0] else if_false()
        out = None
        for branch, line in ((if_true, 'if %s:' % _name(cond[0])), (if_false, 'else:')):
            recording.enter(line)
            got = np.asarray(branch(), dtype=object)
            if out is None:
                out = np.empty(got.shape, dtype=object)
                for index in np.ndindex(*got.shape):
                    out[index] = Sym(recording.name())
            got = np.broadcast_to(got, out.shape)
            for target, value in zip(out.flat, got.flat):
                recording.emit('%s = %s' % (target.name, _name(value)))
            recording.leave()
        return out.view(Traced) if out.shape else out[()]

    @staticmethod
    def sum_rows(a, axis=0):
        """Sum in order (as Arrays.sum_rows), on symbols."""
        a = np.moveaxis(np.asarray(a, dtype=object), axis, 0)
        out = a[0] + a[1]
        for term in a[2:]:
            out = out + term
        return np.asarray(out).view(Traced)


TRACE = _Trace()


def compile_steps(step, constants, flags, state, name='steps', emit=False):
    """
    Trace `step` for one base and compile it with its loop over the steps; return it.

    step(xp, c, s) -> (ok, new): c the constants (arrays, the robot axis last with N = 1)
    and the flags (plain bools), s the state (arrays, N = 1), both by attribute; ok whether
    the step holds, new the state after it (a dict, the names of `state`).

    The function returned, f(n, c, s), takes up to n steps while each one's ok holds and
    returns (the steps taken, the state after them): c and s are flat tuples of floats, the
    arrays of `constants` and `state` in their order, each in C order (`flat`). Its
    source is f.source.

    emit: step returns (ok, new, values) instead, and f(n, c, s, out) appends the tuple of
    values of each step taken to the list `out` (what a step gives besides its state: the
    displacement of each, which the IMU reads).
    """
    recording = _RECORDING[0] = _Recording()
    try:
        c = {k: _symbols('c%d' % i, np.shape(v)) for i, (k, v) in enumerate(constants.items())}
        c.update(flags)
        s = {k: _symbols('s%d' % i, np.shape(v)) for i, (k, v) in enumerate(state.items())}
        got = step(TRACE, SimpleNamespace(**c), SimpleNamespace(**s))
        ok, new = got[:2]
        ok = np.asarray(ok, dtype=object).reshape(-1)
        if ok.size != 1:
            raise ValueError('a step traced for one base gives one ok (shape %s)' % (ok.shape,))
        c_names = [x.name for k in constants for x in c[k].flat]
        s_names = [x.name for k in state for x in s[k].flat]
        n_names = [_name(x) for k in state for x in np.broadcast_to(
            np.asarray(new[k], dtype=object), np.shape(state[k])).flat]
        emitted = []
        if emit:
            values = ', '.join(_name(np.asarray(v, dtype=object).reshape(-1)[0])
                               for v in got[2])
            emitted = ['        out.append((%s,))' % values]
        lines = ['def %s(n, c, s%s):' % (name, ', out' if emit else ''),
                 '    (%s,) = c' % ', '.join(c_names) if c_names else '    del c',
                 '    (%s,) = s' % ', '.join(s_names),
                 '    done = 0',
                 '    while done < n:'] + recording.lines + [
                 '        if not %s:' % _name(ok[0]),
                 '            break'] + emitted + [
                 '        %s = %s' % (', '.join(s_names), ', '.join(n_names)),
                 '        done += 1',
                 '    return done, (%s,)' % ', '.join(s_names)]
    finally:
        _RECORDING[0] = None
    return _compiled(lines, name)


def flat(arrays):
    """Return a dict's arrays as one flat tuple of floats, in order (compile_steps' c, s)."""
    out = []
    for a in arrays.values():
        out += np.ravel(a).tolist()
    return tuple(out)


def unflat(values, like):
    """Invert flat: arrays shaped as those of `like`, by its names, from a flat sequence."""
    out, k = {}, 0
    for name, a in like.items():
        size = int(np.size(a))
        out[name] = np.array(values[k:k + size], dtype=float).reshape(np.shape(a))
        k += size
    return out


def compile_function(law, arity, name='law'):
    """
    Trace law(xp, a_1, ..., a_arity) -> tuple of values on plain floats; return it compiled.

    The function returned takes the arity floats and returns the tuple, making the same
    operations as the law on each element of arrays (its source: f.source).
    """
    recording = _RECORDING[0] = _Recording(indent=1)
    try:
        args = [Sym('a%d' % i) for i in range(arity)]
        out = law(TRACE, *args)
        lines = ['def %s(%s):' % (name, ', '.join(a.name for a in args))] + recording.lines + [
            '    return (%s,)' % ', '.join(_name(np.asarray(v, dtype=object)[()]) for v in out)]
    finally:
        _RECORDING[0] = None
    return _compiled(lines, name)


_NAME = re.compile(r'\bv\d+\b')
_DEFINITION = re.compile(r'^( *)(v\d+) = (.*)$')


def _inlined(lines):
    """
    Put each value used once into the expression that uses it (same block), parenthesized.

    The same operations on the same operands, in the same order of each expression: fewer
    loads and stores of locals, the same floats.
    """
    uses, where = {}, {}
    for k, line in enumerate(lines):
        found = _DEFINITION.match(line)
        for name in _NAME.findall(found.group(3) if found else line):
            uses[name] = uses.get(name, 0) + 1
            where[name] = len(line) - len(line.lstrip())
    pending, out = {}, []
    for line in lines:
        found = _DEFINITION.match(line)
        if found:
            indent, name, expr = found.groups()
            expr = _NAME.sub(lambda m: pending.pop(m.group(), m.group()), expr)
            if uses.get(name) == 1 and where[name] == len(indent):
                pending[name] = '(%s)' % expr
                continue
            line = '%s%s = %s' % (indent, name, expr)
        else:
            line = _NAME.sub(lambda m: pending.pop(m.group(), m.group()), line)
        out.append(line)
    return out


def _compiled(lines, name):
    source = '\n'.join(_inlined(lines)) + '\n'
    scope = {'cos': math.cos, 'sin': math.sin}
    exec(compile(source, '<%s>' % name, 'exec'), scope)  # noqa: S102 - the law's transcript
    function = scope[name]
    function.source = source
    return function
