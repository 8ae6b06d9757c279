"""ROS 2 parameter files (YAML, as rcl reads them): which sections name a node, its values."""

import re


class ParamFileError(ValueError):
    """A parameter file that cannot be read."""


def section_matches(key, node):
    """Whether a parameter file's section (`/**`, `mecanum_driver`, `/ns/*`) names node."""
    pattern = key if key.startswith('/') else '/' + key
    regex = re.escape(pattern).replace(r'/\*\*/', '/(?:.*/)?').replace(r'\*\*', '.*')
    return re.fullmatch(regex.replace(r'\*', '[^/]*'), node) is not None


def read_values(files, node, names):
    """
    Read a node's values from parameter files: {name: value} of those in names, as given.

    Only the sections that name the node (its full name `node`, or a wildcard such as `/**`
    that covers it) count, in the files' order, as rcl applies them. A file that cannot be
    read is a ParamFileError.
    """
    import yaml
    values = {}
    for path in files:
        try:
            with open(path) as f:
                doc = yaml.safe_load(f) or {}
        except (OSError, yaml.YAMLError) as e:
            raise ParamFileError('cannot read the parameter file %s: %s' % (path, e))
        for key, section in doc.items() if isinstance(doc, dict) else ():
            if not (isinstance(section, dict) and section_matches(str(key), node)):
                continue
            params = section.get('ros__parameters', {})
            values.update((k, v) for k, v in params.items() if k in names)
    return values
