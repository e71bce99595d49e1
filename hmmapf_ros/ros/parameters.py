"""Node parameters declared from the settings dataclasses: one source for every default.

Each parameter a node declares is a :class:`ParameterSpec` that names the settings field it
sets, as a root dataclass and a dotted path (``LiveSettings`` and ``'tracker.filter.kind'``
for the tracker's ``filter``). Its default is read from that field's default
(:func:`field_default`), never written twice; a node turns the values it was given into its
settings with :func:`apply_values`, so the dataclass's own validation judges them, at start-up
and when a parameter is set while the node runs (:func:`refusal`).

The ``config/*.yaml`` files are generated from the same specs (:func:`config_yaml`;
``python -m hmmapf_ros.ros.parameters --write`` rewrites them) and a test keeps them equal.

Only :func:`declare` needs rclpy (imported there), so the specs, the defaults and the YAML can
be read and tested without ROS.
"""

from dataclasses import dataclass, fields, MISSING, replace
import math
from pathlib import Path
import sys
import textwrap

from hmmapf_ros.errors import ConfigError

CONFIG_DIR = Path(__file__).resolve().parents[2] / 'config'
ARRAY_TYPES = ('string', 'double', 'integer', 'bool')


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter of a node.

    Attributes
    ----------
    name : str
        The ROS parameter name.
    root : type
        The settings dataclass the value goes into.
    path : str
        The field within ``root`` (dotted for nested settings, e.g. ``'tracker.filter.kind'``).
    description : str
    range : tuple of (number, number), optional
        Inclusive bounds, declared in the parameter's descriptor; every value in them must be
        one the settings accept (a test checks both ends).
    choices : tuple of str, optional
        The allowed strings.
    read_only : bool
        Fixed once the node runs.
    array_type : {'string', 'double', 'integer', 'bool'}, optional
        For list parameters: the element type (so an empty default still declares its type).
    required : bool
        The default is a placeholder the settings refuse: the user must give a value.
    """

    name: str
    root: type
    path: str
    description: str
    range: tuple = None
    choices: tuple = None
    read_only: bool = True
    array_type: str = None
    required: bool = False

    def __post_init__(self):
        if self.array_type is not None and self.array_type not in ARRAY_TYPES:
            raise ConfigError(f'{self.name}: array_type must be one of {ARRAY_TYPES}')
        field_default(self.root, self.path)          # the path must name a field

    @property
    def default(self):
        """The field's default, as a ROS parameter value (tuples become lists)."""
        return to_parameter_value(field_default(self.root, self.path))

    @property
    def source(self):
        """str: ``'Root.path'``, where the default lives."""
        return f'{self.root.__name__}.{self.path}'


def to_parameter_value(value):
    """A settings value as ROS holds it (tuples as lists)."""
    return list(value) if isinstance(value, tuple) else value


def field_default(root, path):
    """The default of a (nested) dataclass field, without constructing ``root``.

    Parameters
    ----------
    root : type
        A dataclass.
    path : str
        Dotted field names; every step but the last must be a dataclass-valued field.

    Returns
    -------
    object
    """
    head, _, rest = path.partition('.')
    match = [f for f in fields(root) if f.name == head]
    if not match:
        raise ConfigError(f'{root.__name__} has no field {head!r}')
    f = match[0]
    if f.default is not MISSING:
        value = f.default
    elif f.default_factory is not MISSING:
        value = f.default_factory()
    else:
        raise ConfigError(f'{root.__name__}.{head} has no default')
    for name in rest.split('.') if rest else ():
        value = getattr(value, name)
    return value


def with_value(settings, path, value):
    """A copy of ``settings`` with the (nested) field at ``path`` replaced; validated."""
    head, _, rest = path.partition('.')
    if rest:
        return replace(settings, **{head: with_value(getattr(settings, head), rest, value)})
    current = getattr(settings, head)
    if isinstance(current, tuple) and isinstance(value, list):
        value = tuple(value)
    return replace(settings, **{head: value})


def apply_values(settings, specs, values):
    """Set every spec of ``settings``' type from ``values`` (name -> value).

    Raises
    ------
    ConfigError
        A value the settings refuse (the message names the parameter).
    """
    for spec in specs:
        if spec.root is type(settings) and spec.name in values:
            try:
                settings = with_value(settings, spec.path, values[spec.name])
            except (ConfigError, TypeError, ValueError) as error:
                raise ConfigError(f'{spec.name}: {error}') from None
    return settings


def build(root, specs, values):
    """``root(**...)`` from the values of the specs that set its top-level fields, then the
    specs of nested fields (``'storage.flush_period_s'``) applied with :func:`apply_values`.

    Raises
    ------
    ConfigError
        The settings refuse the values.
    """
    kwargs, nested = {}, []
    for spec in specs:
        if spec.root is root and spec.name in values:
            if '.' in spec.path:
                nested.append(spec)
                continue
            value = values[spec.name]
            kwargs[spec.path] = tuple(value) if isinstance(value, list) else value
    return apply_values(root(**kwargs), nested, values)


def refusal(spec, value, settings=None):
    """Why ``value`` is refused for ``spec``, or None.

    The choices and the range are checked here; with ``settings`` (an instance of
    ``spec.root``) the settings dataclass judges the value too.
    """
    if spec.choices is not None and value not in spec.choices:
        return f'{spec.name} must be one of {", ".join(spec.choices)}, got {value!r}'
    if spec.range is not None and isinstance(value, (int, float)) and not isinstance(
            value, bool):
        low, high = spec.range
        if not (math.isfinite(value) and low <= value <= high):
            return f'{spec.name} must be in [{low}, {high}], got {value!r}'
    if settings is not None:
        try:
            with_value(settings, spec.path, value)
        except (ConfigError, TypeError, ValueError) as error:
            return f'{spec.name}: {error}'
    return None


def declare(node, specs, on_set=None):
    """Declare ``specs`` on an rclpy node; return their values (name -> value).

    Parameters
    ----------
    node : rclpy.node.Node
    specs : sequence of ParameterSpec
    on_set : callable, optional
        ``on_set(spec, value) -> str or None``: further checks of a new value (its reason to
        refuse it), also for the values given at start-up; the choices and ranges are checked
        before it.

    Raises
    ------
    rclpy.exceptions.ParameterException or ValueError or TypeError
        A value given at start-up is refused (the node reports it and exits).
    """
    from rcl_interfaces.msg import (
        FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
    from rclpy.parameter import Parameter
    by_name = {s.name: s for s in specs}

    def check(parameters):
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is None:
                continue
            reason = refusal(spec, parameter.value) or (
                on_set(spec, parameter.value) if on_set is not None else None)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    # Registered before declaring, so values from the command line or a params file are
    # checked too.
    node.add_on_set_parameters_callback(check)
    array_types = {'string': Parameter.Type.STRING_ARRAY, 'double': Parameter.Type.DOUBLE_ARRAY,
                   'integer': Parameter.Type.INTEGER_ARRAY, 'bool': Parameter.Type.BOOL_ARRAY}
    values = {}
    for spec in specs:
        descriptor = ParameterDescriptor(description=spec.description,
                                         read_only=spec.read_only)
        default = spec.default
        if spec.range is not None:
            low, high = spec.range
            if isinstance(default, int) and not isinstance(default, bool):
                descriptor.integer_range = [IntegerRange(from_value=int(low),
                                                         to_value=int(high), step=0)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(low), to_value=float(high), step=0.0)]
        if spec.choices is not None:
            descriptor.additional_constraints = f'one of {list(spec.choices)}'
        if isinstance(default, list) and not default:
            default = array_types[spec.array_type]
        value = node.declare_parameter(spec.name, default, descriptor).value
        values[spec.name] = list(value or ()) if spec.array_type is not None else value
    return values


# -- the config files --------------------------------------------------------------------------

def _yaml_value(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return "''" if not value else f"'{value}'"
    if isinstance(value, list):
        return '[' + ', '.join(_yaml_value(v) if not isinstance(v, str) else v
                               for v in value) + ']'
    return repr(value)


def _comment(spec):
    text = spec.description.rstrip('.') + '.'
    if spec.required:
        text += ' Required.'
    if spec.choices is not None:
        text += ' One of: ' + ', '.join(spec.choices) + '.'
    if spec.range is not None:
        text += f' Range [{spec.range[0]}, {spec.range[1]}].'
    if spec.read_only:
        text += ' (read-only)'
    return textwrap.wrap(text, width=94, initial_indent='    # ', subsequent_indent='    # ',
                         break_on_hyphens=False)


def config_yaml(specs, preamble):
    """The parameters file of a node: every parameter with its default and description.

    Parameters
    ----------
    specs : sequence of ParameterSpec
    preamble : str
        Comment lines (without '#') at the top: how to use the file.

    Returns
    -------
    str
    """
    lines = ['# ' + line if line else '#' for line in preamble.strip().splitlines()]
    lines += ['/**:', '  ros__parameters:']
    for spec in specs:
        lines += _comment(spec)
        lines.append(f'    {spec.name}: {_yaml_value(spec.default)}')
    return '\n'.join(lines) + '\n'


def node_tables():
    """dict: node name -> (specs, preamble, config file name), for every node with a file."""
    from hmmapf_ros.ros.node_parameters import NODE_TABLES
    return NODE_TABLES


def main(argv=None):
    """``--write``: regenerate config/<node>.yaml; ``--check``: exit 1 if any differs.

    ``--config-dir DIR`` names the config folder (default: the source tree's ``config/``).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    config_dir = Path(argv[argv.index('--config-dir') + 1]) if '--config-dir' in argv \
        else CONFIG_DIR
    stale = []
    for specs, preamble, file_name in node_tables().values():
        path = config_dir / file_name
        text = config_yaml(specs, preamble)
        if not path.is_file() or path.read_text() != text:
            stale.append(path)
            if '--write' in argv:
                path.write_text(text)
    for path in stale:
        print(('wrote ' if '--write' in argv else 'differs: ') + str(path))
    return 1 if stale and '--check' in argv else 0


if __name__ == '__main__':
    sys.exit(main())
