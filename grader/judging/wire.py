"""How values cross between the judge and the student process: plain data, never pickle.

A frame is ``<u32 header length><u32 payload length>``, a JSON header, then a payload of raw
array bytes that the header points into (``"b": [offset, nbytes]``). Arrays are rebuilt with
``np.frombuffer`` from a dtype on an allow-list, after checking that shape, dtype and byte count
agree; nothing is unpickled, and no class is ever looked up by a name the student sent.

Values, judge -> student (:class:`Encoder`, :class:`TrustedDecoder`; networks sent before are kept
by :class:`ModuleCache` and sent again only as a key): numbers, strings, lists,
tuples, dicts, NumPy arrays and Generators, torch tensors and Generators, named tuples and plain
objects (a :class:`course.mdp.TabularMDP`), and ``nn.Module`` s, rebuilt from their class, plain
attributes, parameters, buffers and submodules (so the class must be importable in the student
process: torch, ``course`` or :mod:`grader.testnets`). Every mutable object gets a reference
number, so that the student side can report, after the call, what became of each one.

Values, student -> judge (:class:`AnswerEncoder`, :class:`AnswerDecoder`): the same plain data;
an object the student returns that is one of the arguments comes back as a reference to the
judge's own object; any other object as an :class:`Opaque` placeholder that only carries its
type's name.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import json
import math
import re
import struct
from collections.abc import Callable

import numpy as np

MAX_FRAME_BYTES = 64 << 20  # an answer larger than this is garbage
MAX_HEADER_BYTES = 8 << 20  # JSON becomes objects ~20x its size: the header is bounded before it is parsed
MAX_INT_DIGITS = 80  # an int in a header: a shape, an offset, a count, a 128-bit generator state (39 digits)
MAX_DEPTH = 40
DTYPES = ("bool", "int8", "int16", "int32", "int64", "uint8", "float16", "float32", "float64")
CLASS_PREFIXES = ("torch.", "course.", "grader.testnets", "gymnasium.")  # what the judge may send
_HEAD = struct.Struct("<II")
_DTYPE_NAMES = {np.dtype(n): n for n in DTYPES}


class _Never:
    """Nothing is an instance of it: the stand-in for torch's types while torch is not imported."""


_NO_TORCH = type("NoTorch", (), {"Tensor": _Never, "Generator": _Never, "bfloat16": None,
                                 "nn": type("nn", (), {"Module": _Never, "Parameter": _Never})})


def torch_if_loaded():
    """torch if this process has imported it, else a stand-in whose types match nothing: a process
    that never saw a tensor (notebooks 01-02) need not pay for importing torch."""
    import sys

    return sys.modules.get("torch") or _NO_TORCH


class WireError(ValueError):
    """A frame or a value that does not follow the protocol."""


# --------------------------------------------------------------------------- frames

def write_frame(fd: int, header: dict, payload: list[bytes] = ()) -> None:
    import os

    body = json.dumps(header, allow_nan=True, separators=(",", ":")).encode()
    data = b"".join(payload)
    chunks = [_HEAD.pack(len(body), len(data)), body, data]
    buf = memoryview(b"".join(chunks))
    while buf:
        n = os.write(fd, buf)
        buf = buf[n:]


def _bounded_int(text: str) -> int:
    if len(text) > MAX_INT_DIGITS:
        raise ValueError(f"an integer of {len(text)} digits")
    return int(text)


def read_exact(fd: int, n: int, wait: Callable[[], None] | None = None) -> bytes:
    """``n`` bytes from ``fd``; ``wait()`` is called before each read (it may raise)."""
    import os

    parts, got = [], 0
    while got < n:
        if wait is not None:
            wait()
        chunk = os.read(fd, min(n - got, 1 << 20))
        if not chunk:
            raise EOFError("the other side closed the channel")
        parts.append(chunk)
        got += len(chunk)
    return b"".join(parts)


def read_frame(fd: int, wait: Callable[[], None] | None = None) -> tuple[dict, bytes]:
    head_len, data_len = _HEAD.unpack(read_exact(fd, _HEAD.size, wait))
    if head_len + data_len > MAX_FRAME_BYTES or head_len > MAX_HEADER_BYTES:
        raise WireError(f"a frame of {head_len} + {data_len} bytes (the limits are {MAX_HEADER_BYTES} for "
                        f"the header, {MAX_FRAME_BYTES} in all)")
    try:
        header = json.loads(read_exact(fd, head_len, wait), parse_int=_bounded_int)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError, ValueError, MemoryError) as err:
        raise WireError(f"unreadable header ({type(err).__name__}: {str(err)[:200]})") from None
    if not isinstance(header, dict):
        raise WireError("the header is not an object")
    return header, read_exact(fd, data_len, wait)


# --------------------------------------------------------------------------- judge -> student

def _class_path(obj) -> str:
    cls = type(obj)
    return f"{cls.__module__}:{cls.__qualname__}"


@functools.lru_cache(maxsize=256)
def load_class(path: str):
    module, _, name = path.partition(":")
    if not module.startswith(CLASS_PREFIXES) and module != "builtins":
        raise WireError(f"class {path} may not be sent to the student process")
    obj = importlib.import_module(module)
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


class Encoder:
    """Encodes trusted values (the judge's arguments) into a header tree and a payload.

    ``refs`` lists every mutable object encoded, by reference number; ``leaves`` the numbers
    of the tensors (parameters included) that require grad, whose gradients the student side
    computes for a returned loss."""

    def __init__(self, cache: "ModuleCache | None" = None):
        self.payload: list[bytes] = []
        self.size = 0
        self.refs: list[object] = []
        self._ids: dict[int, int] = {}
        self.cache = cache
        self.torch = torch_if_loaded()

    def blob(self, arr: np.ndarray) -> list[int]:
        data = np.ascontiguousarray(arr).tobytes()
        off = self.size
        self.payload.append(data)
        self.size += len(data)
        return [off, len(data)]

    def _ref(self, obj) -> tuple[int, bool]:
        key = id(obj)
        if key in self._ids:
            return self._ids[key], False
        self.refs.append(obj)
        self._ids[key] = len(self.refs) - 1
        return len(self.refs) - 1, True

    def array(self, arr: np.ndarray) -> dict:
        name = _DTYPE_NAMES.get(arr.dtype)
        if name is None:
            raise WireError(f"arrays of dtype {arr.dtype} cannot be sent")
        return {"dtype": name, "shape": list(arr.shape), "b": self.blob(arr)}

    def tensor_data(self, t) -> dict:
        import torch

        t = t.detach()
        if t.dtype == torch.bfloat16:
            raise WireError("bfloat16 tensors cannot be sent")
        return self.array(t.cpu().contiguous().numpy())

    def value(self, v, depth: int = 0):
        if depth == 0:
            self.torch = torch_if_loaded()
        torch = self.torch

        if depth > MAX_DEPTH:
            raise WireError("value nested too deeply")
        if v is None or isinstance(v, (bool, int, str)):
            return v
        if isinstance(v, float):
            return v if math.isfinite(v) else {"t": "float", "v": repr(v)}
        if isinstance(v, np.generic):
            return {"t": "npscalar", **self.array(np.asarray(v))}
        if isinstance(v, (np.ndarray, torch.Tensor, torch.nn.Module, np.random.Generator, torch.Generator)) or \
                dataclasses.is_dataclass(v) and not isinstance(v, type):
            ref, new = self._ref(v)
            if not new:
                return {"t": "ref", "ref": ref}
            return {"ref": ref, **self._mutable(v, depth)}
        if isinstance(v, tuple) and hasattr(v, "_fields"):
            return {"t": "namedtuple", "cls": _class_path(v), "items": [self.value(x, depth + 1) for x in v]}
        if isinstance(v, (tuple, list)):
            return {"t": type(v).__name__, "items": [self.value(x, depth + 1) for x in v]}
        if isinstance(v, dict) and all(isinstance(k, str) for k in v):
            return {"t": "dict", "items": {k: self.value(x, depth + 1) for k, x in v.items()}}
        if isinstance(v, np.dtype):
            return {"t": "npdtype", "v": v.name}
        raise WireError(f"cannot send a {type(v).__name__} to the student process")

    def _mutable(self, v, depth: int) -> dict:
        torch = self.torch

        if isinstance(v, np.ndarray):
            return {"t": "nd", **self.array(v)}
        if isinstance(v, torch.nn.Parameter):
            return {"t": "param", "rg": v.requires_grad, **self.tensor_data(v)}
        if isinstance(v, torch.Tensor):
            return {"t": "tensor", "rg": v.requires_grad, **self.tensor_data(v)}
        if isinstance(v, np.random.Generator):
            return {"t": "nprng", "cls": type(v.bit_generator).__name__, "state": v.bit_generator.state}
        if isinstance(v, torch.Generator):
            return {"t": "torchrng", **self.tensor_data(v.get_state())}
        if isinstance(v, torch.nn.Module):
            if self.cache is not None:
                node = self.cache.encode(v, self)
                if node is not None:
                    return node
            return self._module(v, depth)
        return {"t": "obj", "cls": _class_path(v),
                "attrs": {k: self.value(x, depth + 1) for k, x in vars(v).items()}}

    def _module(self, m, depth: int) -> dict:
        plain = {k: x for k, x in vars(m).items() if not k.startswith("_") and k != "training"}
        hooked = bool(m._forward_pre_hooks or m._forward_hooks)
        return {"t": "module", "cls": _class_path(m), "training": m.training, "hooked": hooked,
                "attrs": {k: self.value(x, depth + 1) for k, x in plain.items()},
                "params": {k: self.value(p, depth + 1) for k, p in m._parameters.items()},
                "buffers": {k: self.value(b, depth + 1) for k, b in m._buffers.items()},
                "modules": {k: self.value(c, depth + 1) for k, c in m._modules.items()}}


class ModuleCache:
    """The judge's memory of the modules the student process already holds, so that a learning
    check's thousands of calls send only the parameters that changed since the last call.

    A module is cached when it and its submodules carry no hooks and no tensors or modules among
    their plain attributes. An entry is used only while every parameter, buffer and submodule is
    the same object as when it was sent, with the same training flag; a parameter or buffer is
    re-sent when its version counter (bumped by every in-place change, ``copy_`` and optimiser
    steps included) or its ``requires_grad`` moved. The entry keeps its module alive, so an id
    cannot be reused while it is cached."""

    MAX_ENTRIES = 32

    def __init__(self):
        self.entries: dict[int, dict] = {}
        self.next_key = 0
        self.evicted: list[int] = []

    @staticmethod
    def _flat(m) -> tuple[list, list] | None:
        """Preorder: (objects, slots) -- the module, its parameters, buffers, then each child's."""
        import torch

        objects, slots = [], []

        def walk(mod) -> bool:
            if mod._forward_pre_hooks or mod._forward_hooks or mod._backward_hooks or mod._backward_pre_hooks:
                return False
            for k, x in vars(mod).items():
                if not k.startswith("_") and isinstance(x, (torch.Tensor, torch.nn.Module, np.ndarray, list, dict)):
                    return False
            objects.append(mod)
            slots.append(("module", mod, None, mod.training))
            for kind, table in (("param", mod._parameters), ("buffer", mod._buffers)):
                for k, t in table.items():
                    if t is None or t.grad is not None:
                        return False
                    objects.append(t)
                    slots.append((kind, mod, k, t))
            for k, c in mod._modules.items():
                if c is None or not walk(c):
                    return False
            return True

        return (objects, slots) if walk(m) else None

    def encode(self, m, enc: "Encoder") -> dict | None:
        entry = self.entries.get(id(m))
        if entry is not None and entry["module"] is m and self._valid(entry):
            data = {}
            for i, (kind, owner, name, t) in enumerate(entry["slots"]):
                if kind == "module":
                    continue
                if t._version != entry["versions"][i] or t.requires_grad != entry["rg"][i]:
                    data[str(i)] = {"rg": t.requires_grad, **enc.tensor_data(t)}
                    entry["versions"][i], entry["rg"][i] = t._version, t.requires_grad
            refs = [enc._ref(o)[0] for o in entry["objects"]]
            return {"t": "cached", "key": entry["key"], "refs": refs, "data": data}
        flat = self._flat(m)
        if flat is None:
            return None
        objects, slots = flat
        if len(self.entries) >= self.MAX_ENTRIES:
            oldest = next(iter(self.entries))
            self.evicted.append(self.entries.pop(oldest)["key"])
        key = self.next_key
        self.next_key += 1
        enc.cache = None  # the submodules travel inside this entry, not as entries of their own
        try:
            node = enc._module(m, 0)
        finally:
            enc.cache = self
        node["cache_key"] = key
        self.entries[id(m)] = {
            "key": key, "module": m, "objects": objects, "slots": slots,
            "versions": [s[3]._version if s[0] != "module" else None for s in slots],
            "rg": [s[3].requires_grad if s[0] != "module" else None for s in slots],
            "children": [tuple(s[1]._modules.values()) if s[0] == "module" else () for s in slots]}
        return node

    @staticmethod
    def _valid(entry: dict) -> bool:
        for (kind, owner, name, x), children in zip(entry["slots"], entry["children"]):
            if kind == "module":
                if owner.training != x or owner._forward_pre_hooks or owner._forward_hooks or \
                        len(owner._modules) != len(children) or \
                        any(c is not k for c, k in zip(owner._modules.values(), children)):
                    return False
            elif (owner._parameters if kind == "param" else owner._buffers).get(name) is not x or x.grad is not None:
                return False
        return True

    def take_evicted(self) -> list[int]:
        out, self.evicted = self.evicted, []
        return out


def _array(node: dict, payload: bytes) -> np.ndarray:
    dtype, shape, where = node.get("dtype"), node.get("shape"), node.get("b")
    if dtype not in DTYPES:
        raise WireError(f"dtype {dtype!r} is not allowed")
    if not (isinstance(shape, list) and len(shape) <= 8 and all(isinstance(n, int) and 0 <= n < 1 << 31 for n in shape)):
        raise WireError("bad shape")
    if not (isinstance(where, list) and len(where) == 2 and all(isinstance(n, int) and n >= 0 for n in where)):
        raise WireError("bad data reference")
    off, nbytes = where
    dt = np.dtype(dtype)
    if math.prod(shape) * dt.itemsize != nbytes or off + nbytes > len(payload):
        raise WireError("the data does not match its shape")
    return np.frombuffer(payload, dtype=dt, count=math.prod(shape), offset=off).reshape(shape).copy()


def _tensor(node: dict, payload: bytes):
    import torch

    return torch.from_numpy(_array(node, payload))


class TrustedDecoder:
    """The student side's view of the judge's arguments: rebuilds every object, keeping, per
    reference number, the object and (for modules) the original parameter objects."""

    def __init__(self, payload: bytes, cache: dict | None = None):
        self.payload = payload
        self.cache = {} if cache is None else cache  # key -> the preorder objects of a cached module
        self.refs: dict[int, object] = {}
        self.params: dict[int, dict[str, object]] = {}  # module ref -> its Parameter objects at the call
        self.hooked: set[int] = set()  # module refs whose calls the judge records

    def value(self, node):
        if node is None or isinstance(node, (bool, int, str, float)):
            return node
        t = node["t"]
        if t == "cached":
            return self._cached(node)
        if t == "float":
            return float(node["v"])
        if t == "npscalar":
            return _array(node, self.payload)[()]
        if t == "npdtype":
            return np.dtype(node["v"])
        if t == "ref":
            return self.refs[node["ref"]]
        if t in ("tuple", "list"):
            items = [self.value(x) for x in node["items"]]
            return tuple(items) if t == "tuple" else items
        if t == "namedtuple":
            return load_class(node["cls"])(*[self.value(x) for x in node["items"]])
        if t == "dict":
            return {k: self.value(x) for k, x in node["items"].items()}
        ref = node["ref"]
        if t == "nd":
            obj = _array(node, self.payload)
        elif t == "tensor":
            obj = _tensor(node, self.payload).requires_grad_(node["rg"])
        elif t == "param":
            import torch

            obj = torch.nn.Parameter(_tensor(node, self.payload), requires_grad=node["rg"])
        elif t == "nprng":
            obj = np.random.Generator(getattr(np.random, node["cls"])())
            obj.bit_generator.state = node["state"]
        elif t == "torchrng":
            import torch

            obj = torch.Generator()
            obj.set_state(_tensor(node, self.payload))
        elif t == "module":
            obj = self._module(node, ref)
            if "cache_key" in node:
                self.cache[node["cache_key"]] = _preorder(obj)
            return obj
        elif t == "obj":
            cls = load_class(node["cls"])
            obj = cls.__new__(cls)
            self.refs[ref] = obj
            for k, x in node["attrs"].items():
                object.__setattr__(obj, k, self.value(x))
            return obj
        else:
            raise WireError(f"unknown value type {t!r}")
        self.refs[ref] = obj
        return obj

    def _cached(self, node: dict):
        import torch

        objects = self.cache[node["key"]]
        for i, data in node["data"].items():
            t = objects[int(i)]
            with torch.no_grad():
                t.copy_(_tensor(data, self.payload))
            if t.is_leaf and t.dtype.is_floating_point:
                t.requires_grad_(data["rg"])
        for o in objects:
            if isinstance(o, torch.Tensor):
                o.grad = None
        for r, o in zip(node["refs"], objects):
            self.refs[r] = o
            if isinstance(o, torch.nn.Module):
                self.params[r] = dict(o._parameters)
        return objects[0]

    def _module(self, node: dict, ref: int):
        import torch

        cls = load_class(node["cls"])
        m = cls.__new__(cls)
        torch.nn.Module.__init__(m)
        self.refs[ref] = m
        m.training = node["training"]
        for k, x in node["attrs"].items():
            object.__setattr__(m, k, self.value(x))
        for k, x in node["params"].items():
            m._parameters[k] = self.value(x)
        for k, x in node["buffers"].items():
            m._buffers[k] = self.value(x)
        for k, x in node["modules"].items():
            m._modules[k] = self.value(x)
        self.params[ref] = dict(m._parameters)
        if node["hooked"]:
            self.hooked.add(ref)
        return m


def _preorder(m) -> list:
    """A module, its parameters, its buffers, then each child's: the order :class:`ModuleCache` uses."""
    out = [m, *m._parameters.values(), *m._buffers.values()]
    for c in m._modules.values():
        out += _preorder(c)
    return out


# --------------------------------------------------------------------------- student -> judge

class Opaque:
    """Stands, in the judge, for an object the student's function returned that is not plain data."""

    def __repr__(self) -> str:
        return f"<{type(self).__name__}>"


class ReturnedModule(Opaque):
    """A network the student's function returned that is none of the arguments."""


_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,39}")


def opaque_class(name: str) -> type:
    """A placeholder class carrying the (sanitised) type name of what the student returned."""
    name = name if isinstance(name, str) and _NAME.fullmatch(name) else "object"
    return type(name, (Opaque,), {})


class AnswerEncoder(Encoder):
    """The student side's encoder: plain data only; the arguments' objects by reference."""

    def __init__(self, known: dict[int, int]):
        super().__init__()
        self.known = known  # id(object in the student process) -> reference number

    def value(self, v, depth: int = 0):
        if depth == 0:
            self.torch = torch_if_loaded()
        torch = self.torch

        if depth > MAX_DEPTH:
            return {"t": "opaque", "type": "deeply_nested"}
        if id(v) in self.known and not isinstance(v, (bool, int, float, str)) and v is not None:
            return {"t": "ref", "ref": self.known[id(v)]}
        if v is None or isinstance(v, (bool, int, str)):
            return v if not isinstance(v, str) else v[:2000]
        if isinstance(v, float):
            return v if math.isfinite(v) else {"t": "float", "v": repr(v)}
        if isinstance(v, np.generic) and v.dtype in _DTYPE_NAMES:
            return {"t": "npscalar", **self.array(np.asarray(v))}
        if isinstance(v, np.ndarray) and v.dtype in _DTYPE_NAMES:
            return {"t": "nd", **self.array(v)}
        if isinstance(v, torch.Tensor) and v.dtype != torch.bfloat16 and not v.is_complex():
            # A returned tensor's .grad is not sent: no check reads it, and the judge keeps no byte it does not check.
            return {"t": "tensor", "rg": v.requires_grad, "gf": v.grad_fn is not None, **self.tensor_data(v)}
        if isinstance(v, torch.nn.Module):
            return {"t": "module"}
        if isinstance(v, (tuple, list)):
            return {"t": "list" if isinstance(v, list) else "tuple",
                    "items": [self.value(x, depth + 1) for x in v[:10000]]}
        if isinstance(v, dict):
            return {"t": "dict", "items": {str(k)[:200]: self.value(x, depth + 1) for k, x in list(v.items())[:10000]}}
        return {"t": "opaque", "type": type(v).__name__}


class AnswerDecoder:
    """The judge's reading of what the student process sent: validated, plain data; references
    to the judge's own argument objects."""

    def __init__(self, payload: bytes, refs: list[object]):
        self.payload = payload
        self.refs = refs
        self._nodes = 0

    def value(self, node, depth: int = 0):
        self._nodes += 1
        if depth > MAX_DEPTH + 2 or self._nodes > 200_000:
            raise WireError("answer too large or too deeply nested")
        if node is None or isinstance(node, (bool, int, str)):
            return node
        if isinstance(node, float):
            return node
        if not isinstance(node, dict):
            raise WireError("bad value")
        t = node.get("t")
        if t == "float":
            if node.get("v") not in ("nan", "inf", "-inf"):
                raise WireError("bad float")
            return float(node["v"])
        if t == "ref":
            ref = node.get("ref")
            if not isinstance(ref, int) or not 0 <= ref < len(self.refs):
                raise WireError("bad reference")
            return self.refs[ref]
        if t == "npscalar":
            return _array(node, self.payload)[()]
        if t == "nd":
            return _array(node, self.payload)
        if t == "tensor":
            out = _tensor(node, self.payload)
            if node.get("rg") is True and out.dtype.is_floating_point:
                out.requires_grad_(True)
            return out
        if t == "module":
            return ReturnedModule()
        if t in ("list", "tuple"):
            items = node.get("items")
            if not isinstance(items, list):
                raise WireError("bad sequence")
            out = [self.value(x, depth + 1) for x in items]
            return out if t == "list" else tuple(out)
        if t == "dict":
            items = node.get("items")
            if not isinstance(items, dict):
                raise WireError("bad mapping")
            return {str(k): self.value(x, depth + 1) for k, x in items.items()}
        if t == "opaque":
            return opaque_class(node.get("type"))()
        raise WireError(f"unknown value type {t!r}")

    def tensor(self, node) -> "torch.Tensor":  # noqa: F821
        if not isinstance(node, dict):
            raise WireError("bad tensor")
        return _tensor(node, self.payload)
