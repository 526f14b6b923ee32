"""Memory traffic of a compiled XLA program, read from its optimised HLO (issue 27).

XLA's own cost analysis (``harness.bytes_accessed``) is biased two ways on the programs jaxcam
runs, in opposite directions:

- **Loops count once.** A ``while`` (``fori_loop``, ``scan``) adds its body's bytes one time,
  whatever its trip count: the planner's sweep (a loop over the grid's lines) counts as one
  line, a ``lax.scan`` of 32 steps as one step.
- **In-place scatters count whole.** Under ``vmap`` a windowed ``dynamic_update_slice`` (the
  mapper's box write) becomes a scatter, which the CPU compiler wraps in a loop fusion; the
  analysis then charges the whole operand, read and written, although the scatter runs in place
  and touches only its windows.

``traffic`` walks the compiled module instead: every executed instruction reads its operands
and writes its result once, a ``while`` costs its known trip count times its body and
condition, a fusion reads of each parameter only the slices its dynamic-slice / slice / gather
users take, and an in-place update (a dynamic-update-slice or scatter whose operand is the
buffer it writes) moves its update, not its operand. Copies XLA inserts are counted as copies.
The result is the traffic of a program whose every kernel streams its inputs and outputs once
through memory (no cache reuse across kernels): the figure a memory-bound accelerator pays.
``by_source`` splits it by the innermost jaxcam source line of each instruction, as
``benchmarks.profile`` names operations.
"""

from __future__ import annotations

import collections
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from jaxcam.geodesic import is_caller_frame

_DTYPE_BYTES = {"pred": 1, "s8": 1, "u8": 1, "s16": 2, "u16": 2, "f16": 2, "bf16": 2, "s32": 4, "u32": 4,
                "f32": 4, "s64": 8, "u64": 8, "f64": 8, "c64": 8, "c128": 16, "token": 0}
_ARRAY = re.compile(r"\b(pred|s8|u8|s16|u16|f16|bf16|s32|u32|f32|s64|u64|f64|c64|c128)\[([0-9,]*)\]")
_COMPUTATION = re.compile(r"^(ENTRY\s+)?%([\w.\-]+)\s*\(.*\)\s*->.*\{\s*$")
_INSTRUCTION = re.compile(r"^\s*(ROOT\s+)?%([\w.\-]+)\s*=\s*(.*?)\s+([\w\-]+)\((.*)$")
_OPERAND = re.compile(r"%([\w.\-]+)")
# Instructions that move no data of their own.
_FREE = {"parameter", "constant", "get-tuple-element", "tuple", "bitcast", "after-all", "partition-id",
         "replica-id", "opt-barrier", "add-dependency"}
_SLICING = {"dynamic-slice", "slice", "gather"}
_UPDATING = {"dynamic-update-slice", "scatter"}


def shape_bytes(shape_text: str) -> int:
    """Bytes of every array in an HLO shape (a tuple's elements summed)."""
    total = 0
    for dtype, dimensions in _ARRAY.findall(shape_text):
        count = 1
        for dimension in filter(None, dimensions.split(",")):
            count *= int(dimension)
        total += count * _DTYPE_BYTES[dtype]
    return total


@dataclass
class Instruction:
    name: str
    shape: str
    opcode: str
    operands: list[str]
    attributes: str
    root: bool

    @property
    def bytes(self) -> int:
        return shape_bytes(self.shape)

    def attribute(self, key: str) -> str | None:
        match = re.search(rf"\b{key}=%?([\w.\-]+)", self.attributes)
        return match.group(1) if match else None


@dataclass
class Computation:
    name: str
    entry: bool
    instructions: dict[str, Instruction] = field(default_factory=dict)

    @property
    def root(self) -> Instruction:
        return next(instruction for instruction in self.instructions.values() if instruction.root)

    def users(self, name: str) -> list[Instruction]:
        return [instruction for instruction in self.instructions.values() if name in instruction.operands]


def _split_operands(text: str) -> tuple[list[str], str]:
    """(operand names, the attributes after the closing parenthesis) of an instruction's tail."""
    depth = 1
    for index, character in enumerate(text):
        depth += {"(": 1, ")": -1}.get(character, 0)
        if depth == 0:
            return _OPERAND.findall(text[:index]), text[index + 1:]
    return _OPERAND.findall(text), ""


def parse_module(hlo_text: str) -> dict[str, Computation]:
    """The computations of a compiled module's text, by name."""
    computations: dict[str, Computation] = {}
    current = None
    for line in hlo_text.splitlines():
        if current is None:
            match = _COMPUTATION.match(line)
            if match:
                current = Computation(match.group(2), bool(match.group(1)))
                computations[current.name] = current
            continue
        if line.strip() == "}":
            current = None
            continue
        match = _INSTRUCTION.match(line)
        if match:
            operands, attributes = _split_operands(match.group(5))
            current.instructions[match.group(2)] = Instruction(match.group(2), match.group(3), match.group(4),
                                                               operands, attributes, bool(match.group(1)))
    return computations


def _in_place_update(computation: Computation, instruction: Instruction) -> tuple[str, int] | None:
    """(the parameter it updates in place, bytes it moves) when ``instruction`` is a
    dynamic-update-slice or scatter on a parameter of ``computation`` (through bitcasts), else None."""
    if instruction.opcode not in _UPDATING:
        return None
    operand = computation.instructions.get(instruction.operands[0])
    while operand is not None and operand.opcode == "bitcast":
        operand = computation.instructions.get(operand.operands[0])
    if operand is None or operand.opcode != "parameter":
        return None
    if instruction.opcode == "dynamic-update-slice":  # the window written (the update is read as an operand)
        return operand.name, computation.instructions[instruction.operands[1]].bytes
    # A scatter's combiner reads the windows it writes.
    return operand.name, 2 * computation.instructions[instruction.operands[2]].bytes


def _sliced_bytes(computation: Computation, instruction: Instruction) -> int:
    """Bytes a fused computation reads of a slice it takes: the slices taken of it in turn when those
    are all its users (through bitcasts: a gather of a gathered grid reads only the cells the second
    gather picks, the fused code computes no other element), else all of it."""
    total = 0
    frontier = [instruction]
    while frontier:
        current = frontier.pop()
        users = computation.users(current.name)
        if not users or current.root:
            return instruction.bytes
        for user in users:
            if user.opcode == "bitcast":
                frontier.append(user)
            elif user.opcode in _SLICING and user.operands[0] == current.name:
                total += _sliced_bytes(computation, user)
            else:
                return instruction.bytes
    return min(total, instruction.bytes)


def _parameter_read_bytes(computation: Computation, parameter: Instruction, in_place: set[str]) -> int:
    """Bytes a fused computation reads of one parameter: the slices its slicing users take when
    those are all its users (through bitcasts and slices of slices; overlapping slices, such as a
    stencil's shifted neighbours, read no more than the whole parameter; the buffer an update writes in
    place is read only where it is sliced), else all of it."""
    total = 0
    frontier = [parameter]
    while frontier:
        current = frontier.pop()
        for user in computation.users(current.name):
            if user.opcode == "bitcast":
                frontier.append(user)
            elif user.opcode in _SLICING and user.operands[0] == current.name:
                total += _sliced_bytes(computation, user)
            elif parameter.name in in_place and user.opcode in _UPDATING and user.operands[0] == current.name:
                continue  # the buffer written in place: only its slices read above count
            else:
                return parameter.bytes
    return min(total, parameter.bytes)


def _fusion_bytes(computation: Computation) -> int:
    """Traffic of one fused kernel: what it reads of its parameters and what it writes."""
    root = computation.root
    outputs = ([computation.instructions[name] for name in root.operands] if root.opcode == "tuple" else [root])
    in_place, written = set(), 0
    for output in outputs:
        update = _in_place_update(computation, output)
        if update is None:
            written += output.bytes
        else:
            in_place.add(update[0])
            written += update[1]
    read = sum(_parameter_read_bytes(computation, instruction, in_place)
               for instruction in computation.instructions.values() if instruction.opcode == "parameter")
    return read + written


@dataclass
class Traffic:
    """Bytes moved, in all and per instruction (with its trip-count multiplier applied)."""

    total: float = 0.0
    per_instruction: collections.Counter = field(default_factory=collections.Counter)
    unknown_trip_counts: int = 0


def traffic(hlo_text: str, unknown_trips: dict[str, float] | None = None) -> Traffic:
    """The memory traffic of a compiled module (module docstring). A ``while`` whose trip count XLA does not
    know counts once, or ``unknown_trips[its name]`` times (``chunk_loop_trips``: measured means)."""
    computations = parse_module(hlo_text)
    result = Traffic()
    unknown_trips = unknown_trips or {}

    def operand_bytes(computation: Computation, instruction: Instruction) -> int:
        return sum(computation.instructions[name].bytes for name in instruction.operands
                   if name in computation.instructions)

    def walk(computation: Computation, times: float):
        for instruction in computation.instructions.values():
            opcode = instruction.opcode
            if opcode in _FREE:
                continue
            if opcode == "while":
                trips = re.search(r'"known_trip_count":\{"n":"(\d+)"\}', instruction.attributes)
                if trips is None:
                    result.unknown_trip_counts += 1
                count = int(trips.group(1)) if trips else unknown_trips.get(instruction.name, 1)
                walk(computations[instruction.attribute("body")], times * count)
                walk(computations[instruction.attribute("condition")], times * (count + 1))
                continue
            if opcode in ("call", "async-start"):
                callee = instruction.attribute("to_apply") or instruction.attribute("calls")
                if callee in computations:
                    walk(computations[callee], times)
                    continue
            if opcode == "conditional":
                branches = re.findall(r"%([\w.\-]+)", instruction.attributes.split("branch_computations=")[-1]
                                      .split("}")[0]) if "branch_computations" in instruction.attributes else [
                    instruction.attribute("true_computation"), instruction.attribute("false_computation")]
                for branch in branches:  # under vmap every branch runs
                    if branch in computations:
                        walk(computations[branch], times)
                continue
            if opcode == "fusion":
                moved = _fusion_bytes(computations[instruction.attribute("calls")])
            elif opcode in _SLICING:
                moved = 2 * instruction.bytes
            elif opcode == "dynamic-update-slice":  # in place: the update read and written
                moved = 2 * computation.instructions[instruction.operands[1]].bytes
            elif opcode == "scatter":
                moved = 2 * computation.instructions[instruction.operands[2]].bytes
            else:
                moved = operand_bytes(computation, instruction) + instruction.bytes
            result.total += moved * times
            result.per_instruction[instruction.name] += moved * times

    entry = next(computation for computation in computations.values() if computation.entry)
    walk(entry, 1.0)
    return result


_HLO_DTYPES = {"float32": "f32", "bool": "pred", "int32": "s32", "uint8": "u8", "int16": "s16", "int8": "s8",
               "uint32": "u32", "float16": "f16", "bfloat16": "bf16"}


def chunk_loop_trips(hlo_text: str, records: dict) -> tuple[dict[str, float], int]:
    """({while name: mean trips}, loops unmatched) for the chunk loops of ``geodesic.active_only``, whose trip count
    is the chunks that hold an active member. ``records``: {(site, (dtype, shape)): [chunks of each call]}, as
    ``geodesic.recording_chunks`` reports them over a rollout. A loop of unknown trip count is matched to a record
    by its caller's "file:line" (``geodesic.is_caller_frame``) and its first carried array."""
    computations = parse_module(hlo_text)
    stacks = hlo_stacks(hlo_text)
    means = {(site, _HLO_DTYPES.get(dtype, dtype), tuple(shape)): sum(counts) / len(counts)
             for (site, (dtype, shape)), counts in records.items() if counts}
    trips, unmatched = {}, 0
    for computation in computations.values():
        for instruction in computation.instructions.values():
            if instruction.opcode != "while" or '"known_trip_count"' in instruction.attributes:
                continue
            chain = stacks.get(instruction.name, ("", []))[1]
            callers = [text.split(" ")[0] for path, text in chain if is_caller_frame(path)]
            carried = [(dtype, tuple(int(size) for size in dims.split(",") if size))
                       for dtype, dims in _ARRAY.findall(instruction.shape)]
            found = [mean for (site, dtype, shape), mean in means.items()
                     if callers and site == callers[0] and (dtype, shape) in carried]
            if len(found) == 1:
                trips[instruction.name] = found[0]
            else:
                unmatched += 1
    return trips, unmatched


def compiled_traffic(jitted, arguments) -> Traffic:
    """``traffic`` of ``jitted`` compiled for ``arguments``."""
    return traffic(jitted.lower(*arguments).compile().as_text())


_METADATA = re.compile(r'^\s*(?:ROOT\s+)?%?(?P<name>[\w.\-]+)\s*=.*?metadata=\{(?P<metadata>[^}]*)\}')
_TABLE_ROW = re.compile(r'^(\d+)\s+(.*)$')


def _tables(hlo_text: str) -> dict[str, dict[int, str]]:
    """The FileNames, FunctionNames, FileLocations and StackFrames tables at the head of a module's text."""
    tables: dict[str, dict[int, str]] = {}
    current = None
    for line in hlo_text.splitlines():
        if line in ("FileNames", "FunctionNames", "FileLocations", "StackFrames"):
            current = tables.setdefault(line, {})
        elif current is not None and (match := _TABLE_ROW.match(line)):
            current[int(match.group(1))] = match.group(2)
        elif line.strip() == "" or line.startswith(("HloModule", "%", "ENTRY")):
            current = None if line.startswith(("%", "ENTRY")) else current
    return tables


def _frame_chain(tables, frame_id: int) -> list[tuple[str, str]]:
    """[(file path, "file:line function")] of a stack frame, innermost first."""
    files, functions = tables.get("FileNames", {}), tables.get("FunctionNames", {})
    locations, frames = tables.get("FileLocations", {}), tables.get("StackFrames", {})
    chain, seen = [], set()
    while frame_id in frames and frame_id not in seen:
        seen.add(frame_id)
        fields = dict(re.findall(r"(\w+)=(\d+)", frames[frame_id]))
        location = dict(re.findall(r"(\w+)=(\d+)", locations.get(int(fields.get("file_location_id", 0)), "")))
        if location:
            file_name = files.get(int(location["file_name_id"]), "?").strip('"')
            function = functions.get(int(location["function_name_id"]), "?").strip('"')
            chain.append((file_name, f"{Path(file_name).name}:{location['line']} {function}"))
        # Parent ids are printed one above the frame they name (0: none), as the module's
        # text writes them (frame 2 of "<module> -> f" reads parent_frame_id=2 for frame 1).
        frame_id = int(fields.get("parent_frame_id", 0)) - 1
    return chain


def hlo_stacks(hlo_text: str) -> dict[str, tuple[str, list[tuple[str, str]]]]:
    """{HLO instruction name: (op_name, its stack: [(file path, "file:line function")], innermost first)}."""
    tables = _tables(hlo_text)
    stacks = {}
    for line in hlo_text.splitlines():
        match = _METADATA.match(line)
        if not match:
            continue
        metadata = match.group("metadata")
        op_name = re.search(r'op_name="([^"]*)"', metadata)
        frame = re.search(r"stack_frame_id=(\d+)", metadata)
        stacks[match.group("name")] = (op_name.group(1) if op_name else "",
                                       _frame_chain(tables, int(frame.group(1))) if frame else [])
    return stacks


def innermost_source(chain) -> str:
    """"file:line function" of the innermost frame in jaxcam (else the innermost) of a stack (``hlo_stacks``)."""
    ours = [text for file_name, text in chain if "/jaxcam/" in file_name]
    return ours[0] if ours else (chain[0][1] if chain else "")


def hlo_sources(hlo_text: str) -> dict[str, tuple[str, str]]:
    """{HLO instruction name: (op_name, "file:line function")} from a compiled module's text."""
    return {name: (op_name, innermost_source(chain)) for name, (op_name, chain) in hlo_stacks(hlo_text).items()}


def by_source(hlo_text: str, result: Traffic) -> collections.Counter:
    """Bytes per innermost jaxcam source line ("file:line function") of the moving instructions."""
    sources = hlo_sources(hlo_text)
    counter = collections.Counter()
    for name, moved in result.per_instruction.items():
        counter[sources.get(name, ("", ""))[1] or "unknown"] += moved
    return counter


def dump(path: Path, result: Traffic) -> None:
    """The per-instruction bytes as JSON (for a look at where they go)."""
    path.write_text(json.dumps(result.per_instruction.most_common(), indent=1))
