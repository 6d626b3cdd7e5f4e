"""Recorded results: a numpy structured array plus run metadata, and the CSV they stream to."""

import csv
import ctypes
import hashlib
import os

import numpy as np

from ..base.tempdirs import part_name


class Result:
    """Recorded values: `values` is a structured array with field "time" first.

    result["plant.theta"] -> numpy array; result.time; result.names (recorded names);
    result.metadata: dict (FMUs, parameters, settings, wall time, completed, error).
    """

    def __init__(self, values, metadata=None):
        self.values = values
        self.metadata = dict(metadata or {})

    @property
    def time(self):
        return self.values["time"]

    @property
    def names(self):
        return [n for n in self.values.dtype.names if n != "time"]

    @property
    def completed(self):
        return bool(self.metadata.get("completed", False))

    def __getitem__(self, name):
        try:
            return self.values[name]
        except (ValueError, KeyError):
            raise KeyError(f"'{name}' was not recorded; recorded: {self.names}") from None

    def __contains__(self, name):
        return name in self.values.dtype.names

    def __len__(self):
        return len(self.values)

    def __repr__(self):
        state = "completed" if self.completed else "partial"
        return f"<Result {len(self)} rows x {len(self.names)} variables, {state}>"

    def to_csv(self, path):
        """FMI cross-check style CSV: quoted header starting with "time", full precision.
        Written atomically (a temporary name in the same folder, then renamed)."""
        cols = self.values.dtype.names
        sink = CsvSink(path)
        sink.open(list(cols), [self.values.dtype[c].kind for c in cols])
        try:
            for start in range(0, len(self.values), CsvSink.BLOCK_ROWS):
                sink.write_rows(self.values[start:start + CsvSink.BLOCK_ROWS].tolist())
        except BaseException:
            sink.abort()
            raise
        return sink.finish()

    def write_json(self, path):
        """Write the metadata as strict JSON (NaN/inf as null), atomically."""
        from ..base.files import atomic_write
        from .outdir import json_bytes
        atomic_write(path, json_bytes(self.metadata))


class CsvSink:
    """Streams recorded blocks into a CSV written under a temporary name (same folder);
    `finish()` renames it into place and returns rows, bytes and sha256; `abort()` removes it.

    A sink of `simulate`: open(columns, kinds) once before the run (kinds: numpy kind
    letters, "f" float, "i" int, "b" bool), write(block) with 2-D float64 row blocks.
    Floats are written with repr (the shortest text that reads back to the same double).
    """

    BLOCK_ROWS = 4096
    VALUE_BYTES = 25         # the longest text of a value and its comma: -2.2250738585072014e-308,

    def __init__(self, path, before_open=None):
        self.path = os.fspath(path)
        self.before_open = before_open
        self.tmp = None
        self.rows = 0
        self.bytes = 0
        self._sha = hashlib.sha256()
        self._f = None
        self._exact = []          # columns written as integers
        self._mask = None         # the same, one byte per column, for native_csv.c
        self._buffer = None       # the text of a block, reused

    @property
    def is_open(self):
        return self._f is not None

    def open(self, columns, kinds):
        if self.before_open is not None:
            self.before_open()
        self.columns = list(columns)
        self._exact = [j for j, k in enumerate(kinds) if k in "iub"]
        self.tmp = part_name(self.path)
        self._f = open(self.tmp, "wb")
        self._emit(",".join('"' + c.replace('"', '""') + '"' for c in self.columns) + "\n")

    def write(self, block):
        """A 2-D float64 block of rows (time first), formatted in C (native_csv.c: the
        same text as write_rows, Python's repr of each float). A block with an integer
        column value that is not an integer below 2^64 in magnitude (no FMU gives one)
        goes to write_rows."""
        if not len(block):
            return
        block = np.ascontiguousarray(block, dtype=np.float64)
        rows, columns = block.shape
        if self._mask is None:
            self._mask = (ctypes.c_uint8 * columns)(*[j in self._exact for j in range(columns)])
        if self._exact:
            ints = block[:, self._exact]
            if not (np.abs(ints) < 2.0 ** 64).all() or (ints != np.trunc(ints)).any():
                return self.write_rows(block.tolist())
        need = rows * (columns * self.VALUE_BYTES + 1)
        if self._buffer is None or len(self._buffer) < need:
            self._buffer = ctypes.create_string_buffer(need)
        n = native_csv_rows()(block.ctypes.data, rows, columns, self._mask, self._buffer)
        self._emit_bytes(memoryview(self._buffer).cast("B")[:n])
        self.rows += rows

    def write_rows(self, rows):
        if not rows:
            return
        if self._exact:
            rows = [list(r) for r in rows] if isinstance(rows[0], tuple) else rows
            for r in rows:
                for j in self._exact:
                    r[j] = int(r[j])
        self._emit("\n".join([",".join(map(repr, r)) for r in rows]) + "\n")
        self.rows += len(rows)

    def _emit(self, text):
        self._emit_bytes(text.encode())

    def _emit_bytes(self, data):
        self._f.write(data)
        self._sha.update(data)
        self.bytes += len(data)

    def finish(self, **info):
        """Rename into place; {"rows", "columns", "bytes", "sha256", **info}."""
        f, self._f = self._f, None
        try:
            f.flush()
            os.fsync(f.fileno())
        finally:
            f.close()
        os.replace(self.tmp, self.path)
        return {"rows": self.rows, "columns": len(self.columns), "bytes": self.bytes,
                "sha256": self._sha.hexdigest(), **info}

    def abort(self):
        if self._f is not None:
            self._f.close()
            self._f = None
        if self.tmp:
            try:
                os.unlink(self.tmp)
            except OSError:
                pass


class NpySink(CsvSink):
    """Streams recorded blocks into a NumPy .npy file of one structured array: "time" and
    each recorded name as a field (float64; int64 for integer, bool for boolean columns),
    the array `simulate` returns as Result.values and the kind fmpy's simulate_fmu returns:

        values = numpy.load("result.npy")              # numpy / fmpy (fmpy.util.plot_result)
        frame = pandas.DataFrame(numpy.load("result.npy"))
        values = numpy.load("result.npy", mmap_mode="r")  # a large run without reading it all

    Why .npy: NumPy's own documented format (no new dependency), written at disk speed
    (about 8 bytes per value, against about 20 in CSV), read back bit for bit, streamable
    (the header, with the row count, is rewritten at the end), and one line for the
    Python users (numpy, pandas, fmpy); MATLAB reads it with npy-matlab's readNPY.
    A sink of `simulate` like CsvSink, whose life it shares (a temporary name beside the
    file, renamed by finish(), removed by abort()).
    """

    HEADER_BYTES = 4096      # room for the header whatever the row count (rewritten at finish)

    def open(self, columns, kinds):
        if self.before_open is not None:
            self.before_open()
        self.columns = list(columns)
        self.dtype = np.dtype([(c, {"i": "<i8", "u": "<i8", "b": "?"}.get(k, "<f8"))
                               for c, k in zip(self.columns, kinds)])
        self.tmp = part_name(self.path)
        self._f = open(self.tmp, "w+b")
        self._f.write(self._header())

    def _header(self):
        """The .npy header of HEADER_BYTES bytes, in NumPy's format (numpy/lib/format.py):
        version 1.0 (Latin-1 text, 2-byte length) when the column names are Latin-1, else
        version 3.0 (UTF-8 text, 4-byte length), as numpy.save chooses for such names."""
        text = repr({"descr": np.lib.format.dtype_to_descr(self.dtype), "fortran_order": False,
                     "shape": (self.rows,)})
        try:
            head, version, length_bytes = text.encode("latin1"), b"\x01\x00", 2
        except UnicodeEncodeError:
            head, version, length_bytes = text.encode("utf-8"), b"\x03\x00", 4
        size = self.HEADER_BYTES - 8 - length_bytes
        if len(head) + 1 > size:
            raise ValueError(f"{self.path}: the column names need more than "
                             f"{self.HEADER_BYTES} bytes of .npy header")
        head = head + b" " * (size - len(head) - 1) + b"\n"
        return b"\x93NUMPY" + version + size.to_bytes(length_bytes, "little") + head

    def write(self, block):
        if not len(block):
            return
        out = np.empty(len(block), dtype=self.dtype)
        for j, name in enumerate(self.columns):
            out[name] = block[:, j]
        self._f.write(out.tobytes())
        self.rows += len(block)

    def write_rows(self, rows):
        self.write(np.array(rows, dtype=np.float64).reshape(len(rows), len(self.columns)))

    def finish(self, **info):
        """Header with the row count, then rename into place; {"rows", "columns", "bytes",
        "sha256", **info}."""
        f, self._f = self._f, None
        try:
            f.seek(0)
            f.write(self._header())
            f.flush()
            os.fsync(f.fileno())
            f.seek(0)
            sha = hashlib.sha256()
            for chunk in iter(lambda: f.read(1 << 20), b""):
                sha.update(chunk)
            self.bytes = f.tell()
        finally:
            f.close()
        os.replace(self.tmp, self.path)
        return {"rows": self.rows, "columns": len(self.columns), "bytes": self.bytes,
                "sha256": sha.hexdigest(), **info}


RESULT_FORMATS = {".csv": CsvSink, ".npy": NpySink}


def result_sink(path, before_open=None):
    """The sink for a result file, by its extension (RESULT_FORMATS)."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext not in RESULT_FORMATS:
        from .errors import ConfigurationError
        raise ConfigurationError(f"result file {os.fspath(path)!r}: unknown format {ext or '(none)'}; "
                                 f"accepted: {', '.join(RESULT_FORMATS)}")
    return RESULT_FORMATS[ext](path, before_open=before_open)


_CSV_ROWS = []
_HERE = os.path.dirname(os.path.abspath(__file__))


def native_csv_rows():
    """esoservo_csv_rows of native_csv.c (compiled and cached at first use, esoservo.base.cc,
    with the tables of native_csv_table.py before it)."""
    if not _CSV_ROWS:
        from ..base import cc
        from .errors import ConfigurationError
        with open(os.path.join(_HERE, "native_csv.c"), "rb") as f:
            source = f.read()
        with open(os.path.join(_HERE, "native_csv_table.py"), "rb") as f:
            generator = f.read()

        def tables():
            from .native_csv_table import c_header
            return c_header().encode()
        try:
            lib = ctypes.CDLL(cc.cached_shared_library("native_csv", source,
                                                       header=(generator, tables)))
        except cc.CompilerError as e:
            raise ConfigurationError(f"the CSV writer: {e}") from None
        fn = lib.esoservo_csv_rows
        fn.argtypes = [ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64, ctypes.c_void_p,
                       ctypes.c_void_p]
        fn.restype = ctypes.c_int64
        _CSV_ROWS.append(fn)
    return _CSV_ROWS[0]


def read_csv(path):
    """Read a CSV written by `Result.to_csv` (or any cross-check style CSV) into a Result.

    Columns whose every entry is an integer literal become int64, the rest float64.
    A file that is not such a CSV is a ConfigurationError (a ValueError) of one line.
    """
    from .errors import ConfigurationError
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except UnicodeDecodeError as e:
        raise ConfigurationError(f"{path}: not UTF-8 text (byte {e.start})") from None
    except csv.Error as e:
        raise ConfigurationError(f"{path}: not a CSV file ({e})") from None
    if not rows:
        raise ConfigurationError(f"{path}: empty CSV file")
    header, body = rows[0], [r for r in rows[1:] if r]
    for i, r in enumerate(body):
        if len(r) != len(header):
            raise ConfigurationError(
                f"{path}: row {i + 2} has {len(r)} columns, the header has {len(header)}")
    columns = list(zip(*body)) if body else [()] * len(header)
    fields, data = [], []
    for name, col in zip(header, columns):
        try:
            if name != "time" and col and all(_is_int(x) for x in col):
                fields.append((name, np.int64))
                data.append(np.array([int(x) for x in col], dtype=np.int64))
            else:
                fields.append((name, np.float64))
                data.append(np.array([float(x) for x in col], dtype=np.float64))
        except (ValueError, OverflowError) as e:
            raise ConfigurationError(f"{path}: column {name[:40]!r} holds a value that is not a "
                                     f"number ({str(e)[:80]})") from None
    try:
        values = np.zeros(len(body), dtype=fields)
    except (ValueError, TypeError) as e:   # e.g. two columns of one name
        raise ConfigurationError(f"{path}: header {header[:5]}...: {e}") from None
    for (name, _), d in zip(fields, data):
        values[name] = d
    return Result(values, {"source": str(path)})


def _is_int(text):
    t = text.strip()
    if t[:1] in "+-":
        t = t[1:]
    return t.isdigit()
