"""
rclpy glue for the one parameter schema (params.py): declaration, descriptors, refusals.

A node calls declare_schema(node, role, on_change) once in its __init__: every parameter of
its role is declared with the schema's description and range, a refused value stops the node
at start-up and is refused with the schema's reason at run time; an override it does not
know (a typo) is warned about, naming it.
"""

from array import array

from mecanum_base.core.params import BY_NAME, for_node, refusal
from mecanum_base.physics.checks import combination_refusals, combinations
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.parameter import Parameter

_READ_ONLY = ('use_stamped_cmd_vel', 'publish_clock', 'robots', 'initial_pose', 'pose_topic')


def _descriptor(spec, dynamic=False):
    """
    Make the ROS descriptor of a schema entry: its range is the schema's bounds, no other.

    dynamic: declared not set (a fleet's `<name>.<parameter>` not given), so of no type yet.
    """
    d = ParameterDescriptor(description=spec.description, read_only=spec.name in _READ_ONLY,
                            additional_constraints=spec.constraints())
    if spec.default == [] or dynamic:  # an empty list has no ROS type: any list the schema
        d.dynamic_typing = True        # accepts
    if spec.bounds is not None:
        lo, hi = spec.bounds
        if isinstance(spec.default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi))]
        elif isinstance(spec.default, int) and not isinstance(spec.default, bool):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return d


def _as_declared_type(param, spec):
    """
    Take an integer where a double is declared (wheel_radius:=1 means 1.0).

    An empty list (`[]` in a parameter file: no ROS type, so not set) is the empty list.
    """
    if spec is None:
        return param
    if isinstance(spec.default, list) and param.type_ == Parameter.Type.NOT_SET:
        return Parameter(param.name, Parameter.Type.STRING_ARRAY, [])
    if isinstance(spec.default, float) and param.type_ == Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    if (isinstance(spec.default, list) and spec.default and isinstance(spec.default[0], float)
            and param.type_ == Parameter.Type.INTEGER_ARRAY):
        return Parameter(param.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in param.value])
    if (isinstance(spec.default, list) and spec.default and isinstance(spec.default[0], float)
            and param.type_ in (Parameter.Type.DOUBLE, Parameter.Type.INTEGER)):
        # one number where numbers are declared: the list of one (actual_roller_angle:=40)
        return Parameter(param.name, Parameter.Type.DOUBLE_ARRAY, [float(param.value)])
    return param


def _no_scopes(values):
    """Return no scopes: a node of no bases but its own has no `<prefix>.<name>`."""
    return {}


def plain(value):
    """Return a parameter's value as the schema holds it (a list, not rclpy's array.array)."""
    return value.tolist() if isinstance(value, array) else value


def declare_schema(node, role, on_change, scopes=_no_scopes):
    """
    Declare the role's parameters from the schema; returns {name: value}.

    scopes(values) -> {prefix: names}: the same schema entries under a prefix, as
    `<prefix>.<name>` (a fleet's per-robot values), every one declared from the start: with
    its value where given at start-up (a parameter file or -p), checked as its entry is,
    else not set (None: the prefix follows the shared `<name>`) until set at run time. The
    returned dict holds those too (None where not set). An override `<prefix>.<other>` of
    a name not in names is warned about, as is, in a node with scopes, a `<other>.<name>`
    of a schema name under a prefix it does not have (a base's name mistyped).

    A value the schema refuses is refused with its reason, in one wording (params.refusal).
    At start-up every refused value is logged and the node does not start: SystemExit(1)
    (a base with the wrong geometry must not move). At run time the last good value stays,
    a warning says why and the caller of set_parameters gets the reason. on_change() runs
    after every accepted change.
    """
    logger = node.get_logger()
    overrides = getattr(node, '_parameter_overrides', {})  # rclpy keeps --ros-args -p here
    known = {spec.name: spec for spec in for_node(role)}  # full name -> schema entry
    base = dict(known)
    prefixes, declared = [], []
    _check_overrides(logger, overrides, known)
    # Run time: rclpy checks a value's type and range against the descriptor before the
    # on-set callback sees it, in words of its own. So the schema's check runs first, here;
    # a refused value is swapped for the current one (which passes rclpy's checks) and the
    # on-set callback then refuses it with the schema's reason.
    pending = {}

    def pre_set(parameters):
        pending.clear()
        out = []
        for p in parameters:
            spec = known.get(p.name)
            p = _as_declared_type(p, spec)
            if spec is not None and node.has_parameter(p.name):
                reason = spec.validate(p.value)
                if reason is not None:
                    pending[p.name] = refusal(p.name, p.value, reason)
                    p = node.get_parameter(p.name)
            out.append(p)
        set_now = {p.name: p.value for p in out}
        for prefix in [''] + prefixes:  # the checks across parameters, those it touches
            touching = {n for n in base if prefix + n in set_now}
            needed = {n for names, _ in combinations(role, touching) for n in names}
            if not needed or not declared:
                continue
            values = {n: _current(node, set_now, prefix, n) for n in needed}
            for names, text in combination_refusals(values, role, touching):
                for i, p in enumerate(out):
                    if p.name in {prefix + n for n in names} and p.name not in pending:
                        pending[p.name] = text
                        out[i] = node.get_parameter(p.name)
        return out

    def on_set(parameters):
        for p in parameters:
            text = pending.pop(p.name, None)
            if text is not None:
                kept = node.get_parameter(p.name).value
                kept = plain(kept)  # as the user wrote it
                logger.warning(text + ('; keeping %r' % (kept,) if kept is not None else
                                       '; keeping it not set (the shared value)'))
                return SetParametersResult(successful=False, reason=text)
        return SetParametersResult(successful=True)

    node.add_pre_set_parameters_callback(pre_set)
    node.add_on_set_parameters_callback(on_set)
    for name, spec in known.items():
        node.declare_parameter(name, spec.default, _descriptor(spec))
    values = {name: _value(node, name) for name in known}
    scoped, unset = {}, {}
    scoped_prefixes = []
    for prefix, names in scopes(values).items():
        scoped_prefixes.append(prefix)
        for name in names:
            full = prefix + '.' + name
            if _not_set(overrides.get(full)):  # as `ros2 param dump` writes one not set
                del overrides[full]
            (scoped if full in overrides else unset)[full] = known[name]
        for full in sorted(overrides):
            if full.startswith(prefix + '.') and full not in scoped:
                logger.warning('parameter %s: %s takes no %r; ignored' % (
                    full, prefix, full[len(prefix) + 1:]))
    _check_overrides(logger, overrides, scoped)
    known.update(scoped)
    known.update(unset)
    # At once (one parameter event, not one per parameter: a fleet of 50 has some 1500).
    node.declare_parameters('', [(name, spec.default, _descriptor(spec))
                                 for name, spec in scoped.items()]
                            + [(name, None, _descriptor(spec, dynamic=True))
                               for name, spec in unset.items()])
    values.update((name, _value(node, name)) for name in scoped)
    values.update(dict.fromkeys(unset))
    prefixes.extend(prefix + '.' for prefix in scoped_prefixes)
    declared.append(True)
    refused = [text for prefix in [''] + prefixes
               for _, text in combination_refusals(_effective(values, base, prefix), role)]
    for text in refused:
        logger.fatal(text + '; not starting')
    if refused:
        raise SystemExit(1)
    for name in unknown_overrides(node, overrides, scoped_prefixes):
        logger.warning('parameter %s: given, but %s has no such parameter (a typo?); ignored'
                       % (name, node.get_fully_qualified_name()))
    if scopes is not _no_scopes:  # the node of the bases: a base's own value of no base here
        for name in sorted(overrides):
            head, _, tail = name.partition('.')
            if tail in BY_NAME and not node.has_parameter(name):
                logger.warning('parameter %s: given, but %s has no base %s (its bases: %s; a '
                               'typo?); ignored' % (name, node.get_fully_qualified_name(),
                                                    head, ', '.join(scoped_prefixes) or 'none'))
    node.add_post_set_parameters_callback(lambda parameters: on_change())
    return values


def unknown_overrides(node, overrides, prefixes=()):
    """
    List the parameter overrides (-p, --params-file) the node neither declared nor knows.

    rclpy keeps an override of an undeclared parameter without a word (the nodes run with
    allow_undeclared_parameters and automatically_declare_parameters_from_overrides off), so
    a typo (wheel_raduis:=0.04) would leave the default in force. A name of the schema that
    another node declares is no typo: one file (under /**) serves every node; nor is a
    base's own value of one, `<base>.<name>` (robot2.esc_kp: the fleet sim's, for another
    base or another fleet); a name under one of the prefixes is warned about where the
    prefix is (declare_schema's scopes).
    """
    return sorted(name for name in overrides
                  if not node.has_parameter(name) and name not in BY_NAME
                  and name.partition('.')[2] not in BY_NAME
                  and not any(name.startswith(p + '.') for p in prefixes))


def _current(node, set_now, prefix, name):
    """Return what one base would run with after a set: its own value, else the role's."""
    for full in (prefix + name, name):
        if set_now.get(full) is not None:  # (None: a base's own value refused, still unset)
            return set_now[full]
        if node.has_parameter(full) and (full == name or _is_set(node, full)):
            return _value(node, full)
    return BY_NAME[name].default


def _not_set(override):
    """
    Whether a start-up value of a base's own parameter says it is not set.

    `ros2 param dump` writes a value not set as `null`, which rcl reads back as the string
    'null' (`~` likewise); NOT_SET itself. A frame called `null` is not a frame.
    """
    return override is not None and (override.type_ == Parameter.Type.NOT_SET or (
        override.type_ == Parameter.Type.STRING and override.value in ('null', '~')))


def _is_set(node, name):
    """Whether a declared parameter has a value (a fleet's `<name>.<parameter>` may not)."""
    return node.get_parameter(name).type_ != Parameter.Type.NOT_SET


def _effective(values, base, prefix):
    """Return the values one base runs with: the role's, those under prefix ('robot2.') first."""
    own = {name: values.get(prefix + name) for name in base}
    return {name: values[name] if own[name] is None else own[name] for name in base}


def _value(node, name):
    """Return a declared parameter's value (an empty list's, not None)."""
    value = node.get_parameter(name).value
    return [] if value is None else value


def _check_overrides(logger, overrides, specs):
    """
    Check the start-up values of specs ({full name: schema entry}) against the schema.

    Every refused value is logged and the node does not start: SystemExit(1).
    declare_parameter does not run the pre-set callback, so it is done here.
    """
    refused = []
    for name, spec in specs.items():
        if name in overrides:
            overrides[name] = _as_declared_type(overrides[name], spec)
            value = overrides[name].value
            reason = spec.validate(value)
            if reason is not None:
                refused.append(refusal(name, value, reason))
    if refused:
        for text in refused:
            logger.fatal(text + '; not starting')
        raise SystemExit(1)
