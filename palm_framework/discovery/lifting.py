"""Phase 1 across demonstrations (HierGen): merge segments into lifted subtasks.

Segments of all demonstrations are grouped by what their goals constrain: the same attributes
of the same roles (``in_taxi`` of some passenger, ``x`` and ``y`` of the taxi).  A leaf group
whose variables are a subset of another leaf group's, over the same primitives, joins it (a
drive that only had to change x is still a drive to (x, y)); a one-step piece joins the group
its goal and action fit (a pickup where the taxi already stood on the passenger is a ``get``).

Each group becomes a task-graph node.  Objects in its goal become object parameters; goal
values that differ between segments become value parameters (``taxi.x == x``).  Each call of
a child binds the child's parameters from the caller's scope (:mod:`.bindings`: ``x = p.x``
inside ``get(p)``, ``x = p.goal.x`` at the root, looping over passengers); a call whose
arguments fit nothing in the scope is inlined into its caller, and the graph lifted again.
Relevant variables close the goal's variables under the action models: whatever the steps
inside a segment check for their effect on a relevant variable.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from palm_framework.discovery.action_models import ActionModels, ground_changes, ground_parents
from palm_framework.discovery.bindings import CallScope, literal
from palm_framework.discovery.decompose import Segment
from palm_framework.discovery.goals import Classifier, loop_variable
from palm_framework.discovery.instances import Episode, Instance, Role, roles_of, signature
from palm_framework.discovery.task_graph import Call, Node, TaskGraph
from palm_framework.discovery.variables import GroundVar, Vocabulary, value
from palm_framework.hierarchy.loader import primitive_parameters


@dataclass
class Group:
    """Segments that are one lifted subtask."""

    signature: frozenset[tuple[Role, str]]
    leaf: bool
    instances: list[Instance] = field(default_factory=list)
    name: str = ""
    params: dict[str, str] = field(default_factory=dict)
    #: role -> parameter name, and goal attribute -> value parameter name
    role_params: dict[Role, str] = field(default_factory=dict)
    value_params: dict[tuple[Role, str], str] = field(default_factory=dict)
    goal: str = ""

    def schemas(self) -> set[str]:
        """The primitives its segments call directly."""
        out: set[str] = set()
        for inst in self.instances:
            for child in inst.segment.children:
                if child.primitive and not child.piece:
                    out.add(inst.episode.traj.actions[child.start].name)
        return out


class Lifter:
    """Builds the task graph from decomposed demonstrations."""

    def __init__(
        self,
        episodes: Sequence[Episode],
        vocab: Vocabulary,
        models: ActionModels,
        root_goal: Classifier | None,
        name: str,
        gamma: float,
    ) -> None:
        self.episodes = episodes
        self.vocab = vocab
        self.models = models
        self.root_goal = root_goal
        self.name = name
        self.gamma = gamma
        self.groups: list[Group] = []
        self.group_of: dict[int, Group] = {}  # id(segment) -> group
        #: calls found weak while building nodes: (the callers' instances, the child)
        self._weak: list[tuple[list[Instance], Group]] = []
        self._constant_attrs = self._attributes_constant_everywhere()

    # ----------------------------------------------------------------- grouping

    def build(self) -> TaskGraph:
        self._group_segments()
        self._absorb_subsets()
        self._wrap_pieces()
        self._inline_cycles()
        for _ in range(sum(len(g.instances) for g in self.groups) + 1):  # each pass inlines
            self._weak = []
            self._name_groups()
            nodes: dict[str, Node] = {"root": self._root_node()}
            for group in self.groups:
                nodes[group.name] = self._node(group)
            if not self._weak:
                break
            self._inline_weak_calls()
        nodes = _reachable(nodes, "root")
        description = f"Learned from {len(self.episodes)} demonstrations (Phase 1, HierGen-style)."
        return TaskGraph(self.name, self.vocab.domain.name, "root", nodes, self.gamma, description)

    def _composites(self) -> list[tuple[Episode, Segment]]:
        out = []
        for ep in self.episodes:
            stack = list(ep.root.children)
            while stack:
                seg = stack.pop(0)
                if not seg.primitive:
                    out.append((ep, seg))
                    stack.extend(seg.children)
        return out

    def _group_segments(self) -> None:
        by_key: dict[tuple[bool, frozenset[tuple[Role, str]]], Group] = {}
        for ep, seg in self._composites():
            state = ep.traj.states[seg.start]
            roles = roles_of(seg.goal, state, self.vocab)
            key = (seg.leaf, signature(seg.goal, roles))
            group = by_key.get(key)
            if group is None:
                group = by_key[key] = Group(key[1], seg.leaf)
                self.groups.append(group)
            group.instances.append(Instance(ep, seg, roles))
            self.group_of[id(seg)] = group

    def _absorb_subsets(self) -> None:
        """A leaf group whose goal variables are a strict subset of a bigger leaf group's,
        over primitives that group also uses, is that group."""
        for small in sorted(self.groups, key=lambda g: len(g.signature)):
            if not small.leaf:
                continue
            hosts = [
                g
                for g in self.groups
                if g is not small
                and g.leaf
                and small.signature < g.signature
                and _roles_covered(small.signature, g.signature)
                and small.schemas() <= g.schemas()
            ]
            if not hosts:
                continue
            host = max(hosts, key=lambda g: (len(g.instances), len(g.signature)))
            for inst in small.instances:
                self._join(host, inst.episode, inst.segment)
            self.groups.remove(small)

    def _join(self, host: Group, ep: Episode, seg: Segment) -> None:
        """Make ``seg`` an instance of ``host``: its goal widened to ``host``'s variables,
        read at its end."""
        state = ep.traj.states[seg.start]
        roles = roles_of(seg.goal, state, self.vocab)
        for role, _ in host.signature:
            if role not in roles and role[1] is None:
                roles[role] = state.layout.objects[role[0]][0]
        end = ep.traj.states[seg.end]
        for role, attr in host.signature:
            obj = roles.get(role)
            if obj is not None:
                seg.goal[(obj, attr)] = value(end, (obj, attr))
        host.instances.append(Instance(ep, seg, roles))
        self.group_of[id(seg)] = host

    def _wrap_pieces(self) -> None:
        """One-step pieces become calls of the group their goal and action fit."""
        for ep in self.episodes:
            stack = [ep.root]
            while stack:
                seg = stack.pop()
                for child in seg.children:
                    if child.primitive and child.piece:
                        host = self._host_for_piece(ep, child)
                        if host is not None:
                            child.children = []  # stays a one-step segment
                            self._join(host, ep, child)
                    elif not child.primitive:
                        stack.append(child)

    def _inline_cycles(self) -> None:
        """MAXQ graphs are acyclic: where a subtask's segment holds (through other subtasks)
        a segment of its own subtask, that inner segment's steps are inlined into its
        parent, as HI-MAT merges a child whose goal is its parent's."""
        import networkx as nx

        for _ in range(10 * len(self.groups) + 10):
            graph: nx.DiGraph[int] = nx.DiGraph()
            where: dict[tuple[int, int], list[tuple[Segment, int]]] = {}
            for group in self.groups:
                graph.add_node(id(group))
                for inst in group.instances:
                    for i, child in enumerate(inst.segment.children):
                        host = self.group_of.get(id(child))
                        if host is not None:
                            graph.add_edge(id(group), id(host))
                            where.setdefault((id(group), id(host)), []).append((inst.segment, i))
            try:
                cycle = nx.find_cycle(graph)
            except nx.NetworkXNoCycle:
                return
            parent_id, child_id = cycle[-1][:2]
            for parent, _ in where[(parent_id, child_id)]:
                self._inline_children(parent, child_id)

    def _inline_children(self, parent: Segment, group_id: int) -> None:
        children: list[Segment] = []
        for child in parent.children:
            host = self.group_of.get(id(child))
            if host is not None and id(host) == group_id:
                host.instances = [i for i in host.instances if i.segment is not child]
                del self.group_of[id(child)]
                children += child.children or [child]
            else:
                children.append(child)
        parent.children = children
        self.groups = [g for g in self.groups if g.instances]

    def _inline_weak_calls(self) -> None:
        """A call whose arguments fit nothing in the caller's scope (only a constant that
        happened to fit the demonstrations) would send the child to the wrong place on a new
        task: its segments are inlined into the caller instead, as if HierGen had not split
        them off (on Cleanup this flattens what it cannot lift)."""
        for parents, child in self._weak:
            for inst in parents:
                self._inline_children(inst.segment, id(child))

    def _host_for_piece(self, ep: Episode, seg: Segment) -> Group | None:
        state = ep.traj.states[seg.start]
        roles = roles_of(seg.goal, state, self.vocab)
        piece = signature(seg.goal, roles)
        schema = ep.traj.actions[seg.start].name
        fits = [
            g
            for g in self.groups
            if (
                piece == g.signature
                or (g.leaf and piece < g.signature and _roles_covered(piece, g.signature))
            )
            and (schema in g.schemas() or self._calls_primitive(g, schema))
        ]
        return max(fits, key=lambda g: len(g.instances)) if fits else None

    def _calls_primitive(self, group: Group, schema: str) -> bool:
        return any(
            c.primitive and inst.episode.traj.actions[c.start].name == schema
            for inst in group.instances
            for c in inst.segment.children
        )

    # ----------------------------------------------------------------- nodes

    def _name_groups(self) -> None:
        taken = {"root"}
        for group in self.groups:
            parts: list[str] = []
            for (cls, _), attr in sorted(group.signature, key=lambda x: (x[0][0], x[1])):
                if cls not in parts:
                    parts.append(cls)
                parts.append(attr)
            base = "_".join(["reach", *parts])
            name, n = base, 1
            while name in taken:
                n += 1
                name = f"{base}_{n}"
            taken.add(name)
            group.name = name
            self._lift_goal(group)

    def _lift_goal(self, group: Group) -> None:
        """Object roles become parameters, varying goal values value parameters."""
        group.params, group.role_params, group.value_params = {}, {}, {}
        taken: set[str] = set()
        for role in sorted({r for r, _ in group.signature if r[1] is not None}, key=str):
            pname = loop_variable(role[0], taken)
            taken.add(pname)
            group.role_params[role] = pname
            group.params[pname] = role[0]
        literals = []
        attrs = [a for _, a in group.signature]
        for role, attr in sorted(group.signature, key=lambda x: (str(x[0]), x[1])):
            subject = group.role_params.get(role, role[0])
            values = {
                repr(inst.segment.goal.get((inst.roles[role], attr)))
                for inst in group.instances
                if role in inst.roles
            }
            samples = [
                inst.segment.goal[(inst.roles[role], attr)]
                for inst in group.instances
                if role in inst.roles and (inst.roles[role], attr) in inst.segment.goal
            ]
            if len(values) == 1 and samples:
                literals.append(literal(f"{subject}.{attr}", samples[0]))
                continue
            pname = attr if attrs.count(attr) == 1 and attr not in taken else f"{subject}_{attr}"
            taken.add(pname)
            group.value_params[(role, attr)] = pname
            group.params[pname] = self._value_type(role[0], attr)
            literals.append(f"{subject}.{attr} == {pname}")
        group.goal = " and ".join(literals)

    def _value_type(self, cls: str, attr: str) -> str:
        kind = self.vocab.attribute_type(cls, attr)
        known = kind in ("int", "bool", "str") or kind in self.vocab.domain.classes
        return kind if known else "str"

    def _root_node(self) -> Node:
        instances = [Instance(ep, ep.root, {}) for ep in self.episodes if not ep.root.primitive]
        goal = self.root_goal.expression if self.root_goal else None
        relevant = self._relevant([(inst, self._root_goal_vars(inst)) for inst in instances], {})
        children = self._calls(instances, {}, {})
        if not children:
            children = self._primitive_only_root()
        description = "The task: its goal learned as a classifier of the final states."
        return Node("root", {}, goal, None, relevant, children, description)

    def _primitive_only_root(self) -> list[Call]:
        """Every demonstration was one step: the root calls those primitives directly."""
        out: list[Call] = []
        for ep in self.episodes:
            action = ep.traj.actions[0]
            if action.name not in [c.task for c in out]:
                out.append(Call(action.name))
        return out

    def _root_goal_vars(self, inst: Instance) -> set[GroundVar]:
        final = inst.episode.traj.states[-1]
        if self.root_goal is not None:
            return self.root_goal.variables(final)
        return set(inst.segment.goal)

    def _node(self, group: Group) -> Node:
        relevant = self._relevant(
            [(inst, set(inst.segment.goal)) for inst in group.instances], group.role_params
        )
        calls = self._calls(group.instances, group.role_params, group.value_params)
        segments = len(group.instances)
        demos = len({inst.episode.index for inst in group.instances})
        description = f"Learned from {segments} segments of {demos} demonstrations."
        return Node(group.name, group.params, group.goal, None, relevant, calls, description)

    # ----------------------------------------------------------------- relevance

    def _relevant(
        self, instances: Sequence[tuple[Instance, set[GroundVar]]], role_params: Mapping[Role, str]
    ) -> list[str]:
        """The goal's variables closed under what the segments' steps check, lifted."""
        lifted: dict[str, None] = {}
        class_wide: dict[str, list[str]] = {}
        for inst, goal_vars in instances:
            traj, seg = inst.episode.traj, inst.segment
            relevant = set(goal_vars)
            changed = True
            while changed:
                changed = False
                for t in range(seg.start, seg.end):
                    action, state = traj.actions[t], traj.states[t]
                    for effect in set(ground_changes(self.models, action, state)) & relevant:
                        new = set(ground_parents(self.models, action, effect, state)) - relevant
                        if new:
                            relevant |= new
                            changed = True
            by_object = {obj: role for role, obj in inst.roles.items()}
            layout = traj.states[0].layout
            for obj, attr in sorted(relevant, key=lambda v: layout.index(*v)):
                cls = layout.object_class[obj]
                if obj in by_object and by_object[obj] in role_params:
                    lifted.setdefault(f"{role_params[by_object[obj]]}.{attr}", None)
                elif cls in self.vocab.singletons:
                    lifted.setdefault(f"{cls}.{attr}", None)
                elif attr not in class_wide.setdefault(cls, []):
                    class_wide[cls].append(attr)
        out = list(lifted)
        for cls, attrs in class_wide.items():
            var = loop_variable(cls, role_params.values())
            fields = ", ".join(f"{var}.{a}" for a in attrs)
            out.append(
                f"[({fields},) for {var} in {cls}]"
                if len(attrs) == 1
                else f"[({fields}) for {var} in {cls}]"
            )
        return out

    # ----------------------------------------------------------------- calls

    def _calls(
        self,
        parents: Sequence[Instance],
        role_params: Mapping[Role, str],
        value_params: Mapping[tuple[Role, str], str],
    ) -> list[Call]:
        """One call per distinct child, its bindings found over every parent instance."""
        records: dict[str, list[tuple[Instance, Segment]]] = {}
        for inst in parents:
            # a one-step piece that joined a group is a call of its own primitive
            for child in inst.segment.children or [inst.segment]:
                key = self._child_key(inst.episode, child)
                if child is inst.segment:
                    key = inst.episode.traj.actions[child.start].name
                records.setdefault(key, []).append((inst, child))
        calls = []
        for key, recs in records.items():
            call, weak = self._call(key, recs, role_params, value_params)
            calls.append(call)
            group = next((g for g in self.groups if g.name == key), None)
            if weak and group is not None:
                self._weak.append(([inst for inst, _ in recs], group))
        if parents and all(inst.segment.leaf for inst in parents):
            calls += [Call(name) for name in self._siblings([c.task for c in calls])]
        return calls

    def _siblings(self, used: Sequence[str]) -> list[str]:
        """Argument-free primitives that change nothing the used ones do not: a leaf that
        drove north, south and east in the demonstrations may also drive west."""
        primitives = self.vocab.domain.primitives
        changes: set[str] = set()
        for name in used:
            model = self.models.get(name)
            if model is None or primitives[name].params:
                return []
            changes |= model.changes
        return [
            name
            for name, model in self.models.items()
            if name not in used
            and not primitives[name].params
            and model.changes
            and model.changes <= changes
        ]

    def _child_key(self, ep: Episode, child: Segment) -> str:
        group = self.group_of.get(id(child))
        if group is not None:
            return group.name
        return ep.traj.actions[child.start].name

    def _call(
        self,
        key: str,
        records: Sequence[tuple[Instance, Segment]],
        role_params: Mapping[Role, str],
        value_params: Mapping[tuple[Role, str], str],
    ) -> tuple[Call, bool]:
        """The call of child ``key``, and whether some argument fits nothing in the scope."""
        group = next((g for g in self.groups if g.name == key), None)
        scope = CallScope(
            self.vocab,
            self.models,
            self._value_type,
            self._constant_attrs,
            role_params,
            value_params,
            records,
        )
        call = Call(key)
        if group is None:  # a primitive: its arguments are objects
            spec = self.vocab.domain.primitives[key]
            names = list(primitive_parameters(tuple(spec.params)))
            for i, pname in enumerate(names):
                objects = [
                    str(inst.episode.traj.actions[child.start].args[i]) for inst, child in records
                ]
                call.args[pname] = scope.bind_object(spec.params[i], objects)
        else:
            for role, pname in group.role_params.items():
                objects = [self._role_object(group, child, role) for _, child in records]
                call.args[pname] = scope.bind_object(role[0], objects)
            for (role, attr), pname in group.value_params.items():
                targets = [(self._role_object(group, child, role), attr) for _, child in records]
                values = [
                    child.goal.get(target)
                    for (_, child), target in zip(records, targets, strict=True)
                ]
                kind = self._value_type(role[0], attr)
                call.args[pname] = scope.bind_value(values, kind, attr, targets)
        call.loops = scope.loops
        call.when = scope.when()
        return call, scope.weak

    def _role_object(self, group: Group, child: Segment, role: Role) -> str:
        for inst in group.instances:
            if inst.segment is child:
                return inst.roles[role]
        raise KeyError(role)

    def _attributes_constant_everywhere(self) -> set[tuple[str, str]]:
        """``(class, attr)`` whose value never varies in any demonstrated state."""
        seen: dict[tuple[str, str], set[Any]] = {}
        for ep in self.episodes:
            for state in ep.traj.states:
                layout = state.layout
                for cls, names in layout.objects.items():
                    for attr in layout.attributes[cls]:
                        bucket = seen.setdefault((cls, attr), set())
                        bucket.update(repr(state.get(n, attr)) for n in names)
        return {k for k, v in seen.items() if len(v) <= 1}


def _reachable(nodes: dict[str, Node], root: str) -> dict[str, Node]:
    """The nodes a call path from the root reaches, in their order."""
    seen, stack = {root}, [root]
    while stack:
        for call in nodes[stack.pop()].children:
            if call.task in nodes and call.task not in seen:
                seen.add(call.task)
                stack.append(call.task)
    return {name: node for name, node in nodes.items() if name in seen}


def _roles_covered(small: frozenset[tuple[Role, str]], big: frozenset[tuple[Role, str]]) -> bool:
    """Whether every object role of ``big`` (not a singleton) is one ``small`` has too, so a
    segment of ``small`` can fill all of ``big``'s parameters."""
    return {r for r, _ in big if r[1] is not None} <= {r for r, _ in small}
