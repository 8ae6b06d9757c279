"""
The documents are the interface: held to the code, both ways.

docs/interface.md has a row for every schema parameter, with the schema's default and range;
a row for every executable (setup.py's console scripts); and, from the nodes themselves run
as a user runs them, every topic they publish or take (with its type), every service, every
key of their /diagnostics, every watched topic and every kind of bad input: none missing
from the page, none on the page that the code does not have. The bad-input kinds come from
the running node (each counted from 0) and from the code that counts them (the `.bad('kind'`
calls, read from the source). The same for the parameters refused only together: every
check across parameters (checks.COMBINATIONS) of each node, named as its refusal names
them, and nothing else. The README names every module in its layout and every
executable. README.md and docs/*.md link to nothing outside the repository, every relative
link and picture resolves (anchors included), and no issue numbers are quoted; the LICENSE is
the Apache-2.0 that package.xml names.
"""

import ast
import glob
import os
import re
import time

from diagnostic_msgs.msg import DiagnosticArray
from mecanum_base.core import params
from mecanum_base.physics import checks
from mecanum_base.ros.reporting import _PARAMETER_SERVICES
from mecanum_base.tools.harness import wait_until
import pytest

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
PACKAGE = os.path.join(ROOT, 'mecanum_base')
INTERFACE = os.path.join(ROOT, 'docs', 'interface.md')
DOCS = ([os.path.join(ROOT, 'README.md')] + sorted(glob.glob(os.path.join(ROOT, 'docs', '*.md')))
        + [os.path.join(ROOT, 'bench', 'README.md')])
CODE_PAGE = os.path.join(ROOT, 'docs', 'code.md')
README_LINES = 250  # a newcomer reads it top to bottom; the rest lives in docs/ and bench/
LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)(?:\s+"[^"]*")?\)')


def read(path):
    with open(path, encoding='utf-8') as f:
        return f.read()


def table_rows(text):
    """Map `name` -> the cells of its row, for every table row whose first cell is code."""
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if line.startswith('|') and re.fullmatch(r'`[^`]+`', cells[0]):
            rows.setdefault(cells[0].strip('`'), cells[1:])
    return rows


def shown(value):
    """Write a default as docs/interface.md does."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list):
        return '[' + ', '.join(shown(v) for v in value) + ']'
    if isinstance(value, float):
        return '%g' % value
    return str(value) or '""'


@pytest.mark.parametrize('p', params.SCHEMA, ids=[p.name for p in params.SCHEMA])
def test_every_parameter_is_documented_with_its_default_and_range(p):
    rows = table_rows(read(INTERFACE))
    assert p.name in rows, 'docs/interface.md has no row for %s' % p.name
    default, accepted, meaning = rows[p.name][:3]
    assert default == shown(p.default), p.name
    assert accepted == (params.range_text(p.bounds) if p.bounds is not None else '-'), p.name
    assert meaning, p.name


def anchors(text):
    """Return the heading links of a Markdown file, made as GitHub makes them."""
    out = set()
    for heading in re.findall(r'^#+\s+(.+?)\s*$', text, flags=re.M):
        slug = re.sub(r'[^\w\- ]', '', heading.lower()).replace(' ', '-')
        out.add(slug)
    return out


@pytest.mark.parametrize('path', DOCS, ids=[os.path.relpath(p, ROOT) for p in DOCS])
def test_links_stay_inside_and_resolve(path):
    text = read(path)
    assert not re.search(r'\b(https?|ftp)://', text), 'a link outside the repository'
    for target in LINK.findall(text):
        assert not re.match(r'^[a-z][a-z0-9+.-]*:', target, flags=re.I), target  # a scheme
        file_part, _, fragment = target.partition('#')
        where = path
        if file_part:
            assert not file_part.startswith('/'), target
            where = os.path.normpath(os.path.join(os.path.dirname(path), file_part))
            assert where.startswith(ROOT + os.sep), '%s leaves the repository' % target
            assert os.path.exists(where), '%s does not resolve' % target
        if fragment and where.endswith('.md'):
            assert fragment in anchors(read(where)), '%s: no such heading' % target


@pytest.mark.parametrize('path', DOCS, ids=[os.path.relpath(p, ROOT) for p in DOCS])
def test_no_issue_numbers(path):
    text = read(path)
    found = re.findall(r'\bissues?\s*#?\s*\d+|(?<![\w&])#\d+\b', text, flags=re.I)
    assert not found, found


def test_license_is_the_apache_2_0_package_xml_names():
    assert '<license>Apache-2.0</license>' in read(os.path.join(ROOT, 'package.xml'))
    text = read(os.path.join(ROOT, 'LICENSE'))
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text
    assert 'TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION' in text
    assert 'END OF TERMS AND CONDITIONS' in text


def test_the_fault_table_names_tests_that_exist():
    """Every test docs/faults.md names (test_x.py::name) is a test function in that file."""
    named = re.findall(r'(test_\w+\.py)::(\w+)', read(os.path.join(ROOT, 'docs', 'faults.md')))
    assert len(named) >= 20
    for filename, test in named:
        source = read(os.path.join(ROOT, 'test', filename))
        assert re.search(r'^def %s\(' % test, source, re.M), (filename, test)


# The interface page, read as tables -----------------------------------------------------

def sections(text):
    """Map each '## ' heading of a Markdown text to the text under it (its ### included)."""
    out, name = {}, None
    for line in text.splitlines():
        if line.startswith('## '):
            name = line[3:].strip()
            out[name] = []
        elif name is not None:
            out[name].append(line)
    return {k: '\n'.join(v) for k, v in out.items()}


def tables(text):
    """Return every table in text as a list of rows, each {header: cell}."""
    found, header = [], None
    for line in text.splitlines() + ['']:
        if not line.startswith('|'):
            header = None
            continue
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if header is None:
            header, rows = cells, []
            found.append(rows)
        elif not all(set(c) <= set('-: ') for c in cells):
            rows.append(dict(zip(header, cells)))
    return found


def section_rows(name):
    """Return all table rows of one section of docs/interface.md."""
    text = sections(read(INTERFACE)).get(name)
    assert text is not None, 'docs/interface.md has no section %r' % name
    return [row for table in tables(text) for row in table]


def code(cell):
    """Return the first `code` of a cell ('`odom`' -> 'odom')."""
    m = re.search(r'`([^`]+)`', cell)
    return m.group(1) if m else cell


def node_words(cell, words):
    """Return the nodes a cell names ('driver, sim, with `publish_clock`' -> {'driver', 'sim'})."""
    return {w for w in re.split(r'[,\s()]+', cell) if w in words}


# The code, read statically --------------------------------------------------------------

def executables():
    """Return setup.py's console scripts: {name: 'module:function'}."""
    tree = ast.parse(read(os.path.join(ROOT, 'setup.py')))
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(
                getattr(t, 'id', None) == 'executables' for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError('setup.py has no executables = {...}')


def module_source(entry):
    """Return the source of an executable's module ('mecanum_base.nodes.driver:main')."""
    module = entry.split(':')[0].split('.')
    return read(os.path.join(ROOT, *module) + '.py')


def nodes():
    """Return the nodes reporting on /diagnostics: {executable: its word in the docs}."""
    return {name: name[len('mecanum_'):] for name, entry in executables().items()
            if 'main_for(' in module_source(entry) and "'/diagnostics'" in module_source(entry)}


def counted_kinds(source):
    """Return the bad-input kinds a module counts by name: the literal first argument of .bad()."""
    kinds = set()
    for node in ast.walk(ast.parse(source)):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr == 'bad' and node.args
                and isinstance(node.args[0], ast.Constant)
                and isinstance(node.args[0].value, str)):
            kinds.add(node.args[0].value)
    return kinds


def test_every_executable_is_documented_and_every_documented_one_exists():
    documented = {code(r['name']) for r in section_rows('Executables')}
    assert documented == set(executables()), (
        'docs/interface.md Executables: missing %s, not an executable %s' % (
            sorted(set(executables()) - documented), sorted(documented - set(executables()))))
    readme = read(os.path.join(ROOT, 'README.md'))
    for name in executables():
        assert '`%s`' % name in readme, 'the README does not name %s' % name


def test_the_layouts_name_every_folder_and_module():
    """The README's layout names every folder; docs/code.md's every folder and module."""
    readme = sections(read(os.path.join(ROOT, 'README.md')))['Layout']
    layout = sections(read(CODE_PAGE))['Layout']
    for path in sorted(glob.glob(os.path.join(PACKAGE, '*', '__init__.py'))):
        folder = os.path.basename(os.path.dirname(path))
        for where, text in (('the README', readme), ('docs/code.md', layout)):
            assert '`mecanum_base/%s/`' % folder in text, \
                'the layout in %s does not name the folder %s' % (where, folder)
    for path in sorted(glob.glob(os.path.join(PACKAGE, '*', '*.py'))):
        name = os.path.relpath(path, PACKAGE)
        if not name.endswith('__init__.py'):
            assert '`%s`' % name in layout, 'the layout in docs/code.md does not name %s' % name


def test_the_readme_is_short():
    lines = read(os.path.join(ROOT, 'README.md')).count('\n')
    assert lines <= README_LINES, (
        'README.md has %d lines, more than %d: move the detail to docs/ or bench/'
        % (lines, README_LINES))


# A range as the documents write one: [lo, hi], (lo, hi], ... or `from lo to hi`.
_NUMBER = r'-?\d+(?:\.\d+)?(?:e[+-]?\d+)?'
RANGE = re.compile(r'(?P<open>[\[(])\s*(?P<lo>%s)\s*,\s*(?P<hi>%s)\s*(?P<close>[\])])'
                   r'|\bfrom (?P<flo>%s) to (?P<fhi>%s)\b' % ((_NUMBER,) * 4), re.I)


def ranges_in(text):
    """Return every range written in text: (lo, hi, lo included, hi included)."""
    out = []
    for m in RANGE.finditer(text):
        if m.group('flo') is not None:
            out.append((float(m.group('flo')), float(m.group('fhi')), True, True))
        else:
            out.append((float(m.group('lo')), float(m.group('hi')), m.group('open') == '[',
                        m.group('close') == ']'))
    return out


def accepted_ranges(p):
    """Return the ranges the schema accepts for p: its bounds, or those its check words."""
    if p.bounds is not None:
        return {(float(p.bounds[0]), float(p.bounds[1]), True, True)}
    return set(ranges_in(p.constraints()))


@pytest.mark.parametrize('path', DOCS, ids=[os.path.relpath(p, ROOT) for p in DOCS])
def test_every_range_a_document_gives_a_parameter_is_the_schemas(path):
    """
    Give every parameter the schema's range, wherever a document gives one.

    In every table row that names a parameter, and every refusal quoted: the range the
    schema accepts (inclusive bounds: `[lo, hi]` or `from lo to hi`, never `(0, 10]`).
    """
    text = read(path)
    found = []
    for table in tables(text):
        for row in table:
            cells = list(row.items())
            name = code(cells[0][1]) if cells else ''
            if name not in params.BY_NAME:
                continue
            said = ' '.join(cell for header, cell in cells[1:] if header != 'default')
            found += [(name, r) for r in ranges_in(said)]
    for name, reason in re.findall(r'parameter ([\w.]+): .*? refused, (must be [^`\n]*)', text):
        if name in params.BY_NAME:
            found += [(name, r) for r in ranges_in(reason)]
    for name, r in found:
        assert r in accepted_ranges(params.BY_NAME[name]), (
            '%s: %s given as %s, the schema accepts %s' % (
                os.path.relpath(path, ROOT), name, r, params.BY_NAME[name].constraints()))


def test_every_combination_refusal_is_documented_and_every_documented_one_exists():
    words = nodes()
    rows = section_rows('Refusals')
    assert rows, 'docs/interface.md Refusals: no table of the combinations'
    for word in words.values():
        # the names as the refusal words them: 'parameter a, b: (1, 2) refused, ...'
        refused = {', '.join(names) for names, _ in checks.combinations(word)}
        documented = {code(r['parameters']) for r in rows
                      if word in node_words(r['node'], set(words.values()))}
        assert refused == documented, (
            'docs/interface.md Refusals, %s: not documented %s, never refused %s' % (
                word, sorted(refused - documented), sorted(documented - refused)))
    assert all(r['refused when'] for r in rows)
    # every check of the schema is some node's
    assert {names for names, _ in checks.COMBINATIONS} == {
        names for word in words.values() for names, _ in checks.combinations(word)}


# The nodes, run ---------------------------------------------------------------------------

def _graph(node, name, ns):
    """Return (publishers, subscriptions, services) of a node: {relative name: [types]}."""
    def relative(items):
        out = {}
        for topic, types in items:
            if topic.startswith(ns + '/'):
                topic = topic[len(ns) + 1:]
            out[topic] = sorted(types)
        return out
    return (relative(node.get_publisher_names_and_types_by_node(name, ns)),
            relative(node.get_subscriber_names_and_types_by_node(name, ns)),
            relative(node.get_service_names_and_types_by_node(name, ns)))


def _settled_graphs(node, named, timeout=20.0, steady=1.0):
    """
    Return every node's _graph once all are discovered: {(name, namespace): graph}.

    Discovered: each has its parameter services and its /diagnostics publisher, and no
    graph has changed for `steady` seconds (Fast DDS reports a new process's endpoints one
    by one, sometimes seconds apart).
    """
    def now():
        return {key: _graph(node, *key) for key in named}

    def has_all(pub, srv):
        return '/diagnostics' in pub and _PARAMETER_SERVICES <= {
            s.rsplit('/', 1)[-1] for s in srv}

    def complete(graphs):
        return all(has_all(pub, srv) for pub, _, srv in graphs.values())

    deadline = time.monotonic() + timeout
    last, since = now(), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.1)
        graphs = now()
        if graphs != last:
            last, since = graphs, time.monotonic()
        elif complete(graphs) and time.monotonic() - since >= steady:
            break
    assert complete(last), 'not discovered: %s' % sorted(
        key for key, (pub, _, srv) in last.items() if not has_all(pub, srv))
    return last


# The tests of the running nodes share one run of them: one worker takes them all.
ON_THE_RUNNING_NODES = pytest.mark.xdist_group('test_docs_running')


@pytest.fixture(scope='module')
def running(rclpy_context):
    """
    Run every node of the package with the defaults: its graph and /diagnostics keys.

    A node that can own the time (publish_clock) runs twice, owning it and following the
    node clock, so that what either mode has is seen. Returns {word: {'pub', 'sub', 'srv':
    {name: [types]}, 'keys': {'node', 'topics': {keys}}}}, the union over its runs.
    """
    from mecanum_base.tools.harness import NodeProcess, TestNode
    ns = '/docs_%d' % os.getpid()
    test_node = TestNode('docs_check_%d' % os.getpid())
    diag = test_node.collect(DiagnosticArray, '/diagnostics', 1000)
    runs = []  # (word, executable, namespace, process)
    for name, word in nodes().items():
        declared = {p.name for p in params.SCHEMA if word in p.nodes}
        modes = [{'publish_clock': True}, {}] if 'publish_clock' in declared else [{}]
        for i, extra in enumerate(modes):
            where = '%s/%s%d' % (ns, word, i)
            runs.append((word, name, where, NodeProcess(name, namespace=where, params=extra)))
    try:
        statuses = {}

        def seen(suffix=''):
            for msg in diag.messages:
                for st in msg.status:
                    statuses.setdefault(st.name, {kv.key for kv in st.values})
            return all('%s/%s%s' % (w, n, suffix) in statuses for _, n, w, _ in runs)
        assert wait_until(seen, 30.0), (sorted(statuses), [p.output() for *_, p in runs])
        wait_until(lambda: seen(': topics'), 5.0)  # a node without graph checks has none
        graphs = _settled_graphs(test_node.node, [(name, where) for _, name, where, _ in runs])
        out = {}
        for word, name, where, proc in runs:
            pub, sub, srv = graphs[name, where]
            got = out.setdefault(word, {'pub': {}, 'sub': {}, 'srv': {},
                                        'keys': {'node': set(), 'topics': set()}})
            for kind, found in (('pub', pub), ('sub', sub), ('srv', srv)):
                for topic, types in found.items():
                    got[kind][topic] = sorted(set(got[kind].get(topic, [])) | set(types))
            got['keys']['node'] |= statuses['%s/%s' % (where, name)]
            got['keys']['topics'] |= statuses.get('%s/%s: topics' % (where, name), set())
        yield out
    finally:
        for *_, proc in runs:
            proc.stop()
        test_node.close()


def _joint_names():
    return params.BY_NAME['wheel_joint_names'].default


def documented_keys(word):
    """Return the /diagnostics keys docs/interface.md gives a node, as written (placeholders)."""
    words = set(nodes().values())
    return {code(r['key']) for r in section_rows('Diagnostics')
            if word in node_words(r['node'], words)}


def emitted_keys(keys):
    """Write keys as the page does: `<joint>.x`, `bad_input.<kind>`, `<topic>.publishers`."""
    out, kinds, watched = set(), set(), set()
    for key in keys:
        joint = next((j for j in _joint_names() if key.startswith(j + '.')), None)
        if key.startswith('bad_input.'):
            kinds.add(key[len('bad_input.'):])
            key = 'bad_input.<kind>'
        elif joint is not None:
            key = '<joint>' + key[len(joint):]
        elif key.endswith('.publishers') and not key.endswith('wrong_type_publishers'):
            watched.add(key[:-len('.publishers')])
            key = '<topic>.publishers'
        out.add(key)
    return out, kinds, watched


@ON_THE_RUNNING_NODES
def test_every_diagnostic_key_is_documented_and_every_documented_one_is_emitted(running):
    for word, seen in running.items():
        keys, _, _ = emitted_keys(seen['keys']['node'] | seen['keys']['topics'])
        documented = documented_keys(word)
        assert keys == documented, (
            'docs/interface.md Diagnostics, %s: not documented %s, never emitted %s' % (
                word, sorted(keys - documented), sorted(documented - keys)))


@ON_THE_RUNNING_NODES
def test_every_bad_input_kind_is_documented_and_every_documented_one_is_counted(running):
    words = set(nodes().values())
    for name, word in nodes().items():
        seen = running[word]
        _, kinds, _ = emitted_keys(seen['keys']['node'])
        counted = counted_kinds(module_source(executables()[name]))
        documented = {code(r['kind']) for r in section_rows('Bad input')
                      if word in node_words(r['node'], words)}
        assert kinds | counted <= documented, (
            'docs/interface.md Bad input, %s: not documented %s' % (
                word, sorted((kinds | counted) - documented)))
        assert documented <= kinds | counted, (
            'docs/interface.md Bad input, %s: never counted %s' % (
                word, sorted(documented - kinds - counted)))


@ON_THE_RUNNING_NODES
def test_every_watched_topic_is_documented_and_every_documented_one_is_watched(running):
    words = set(nodes().values())
    for word, seen in running.items():
        _, _, watched = emitted_keys(seen['keys']['topics'])
        documented = {code(r['topic']) for r in section_rows('Other writers')
                      if word in node_words(r['node'], words)}
        assert watched == documented, (word, sorted(watched), sorted(documented))


def _tf_installed():
    try:
        import tf2_msgs.msg  # noqa: F401
    except ImportError:
        return False
    return True


_ROS_OWN = ('/rosout', '/parameter_events')


@ON_THE_RUNNING_NODES
@pytest.mark.parametrize('direction, column', [('pub', 'publisher'), ('sub', 'subscriber')])
def test_every_topic_is_documented_with_its_type_and_every_documented_one_exists(
        running, direction, column):
    words = set(nodes().values())
    rows = section_rows('Topics')
    for word, seen in running.items():
        actual = {t: types for t, types in seen[direction].items() if t not in _ROS_OWN}
        documented = {code(r['topic']): r for r in rows
                      if word in node_words(r[column], words)}
        missing = sorted(set(actual) - set(documented))
        assert not missing, 'docs/interface.md Topics: %s %ss %s, not documented' % (
            word, direction, missing)
        for topic, types in actual.items():
            for t in types:
                assert '`%s`' % t in documented[topic]['type'], (word, topic, t)
        absent = set(documented) - set(actual)
        if not _tf_installed():
            absent.discard('/tf')  # published only where tf2_msgs is installed
        assert not absent, 'docs/interface.md Topics: %s does not %s %s' % (
            word, column.replace('er', ''), sorted(absent))


@ON_THE_RUNNING_NODES
def test_every_service_is_documented_and_every_documented_one_exists(running):
    words = set(nodes().values())
    rows = section_rows('Services')
    for word, seen in running.items():
        actual = {s: types for s, types in seen['srv'].items()
                  if s.rsplit('/', 1)[-1] not in _PARAMETER_SERVICES}
        documented = {code(r['service']): r for r in rows
                      if word in node_words(r['node'], words)}
        assert set(actual) == set(documented), (word, sorted(actual), sorted(documented))
        for service, types in actual.items():
            for t in types:
                assert '`%s`' % t in documented[service]['type'], (word, service, t)
