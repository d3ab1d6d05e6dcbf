"""Memory: what the machine has left for a bake, and the most a bake used."""
import ctypes
import os
import sys
import tracemalloc

_STATUS = "/proc/self/status"
_CLEAR_REFS = "/proc/self/clear_refs"


def available_memory():
    """Bytes of memory the machine can give a bake now without swapping: Linux's
    MemAvailable, Windows' available physical memory, macOS's free, inactive, speculative
    and purgeable pages; 8 GiB where none of these can be read."""
    for read in (_linux_available, _windows_available, _macos_available):
        try:
            got = read()
        except (OSError, ValueError, AttributeError, KeyError):
            got = None
        if got:
            return int(got)
    return 8 << 30


def _linux_available():
    if not sys.platform.startswith("linux"):
        return None
    with open("/proc/meminfo") as f:
        for line in f:
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


class _MemoryStatusEx(ctypes.Structure):  # Windows' MEMORYSTATUSEX
    _fields_ = [("dwLength", ctypes.c_ulong), ("dwMemoryLoad", ctypes.c_ulong),
                ("ullTotalPhys", ctypes.c_ulonglong), ("ullAvailPhys", ctypes.c_ulonglong),
                ("ullTotalPageFile", ctypes.c_ulonglong), ("ullAvailPageFile", ctypes.c_ulonglong),
                ("ullTotalVirtual", ctypes.c_ulonglong), ("ullAvailVirtual", ctypes.c_ulonglong),
                ("ullAvailExtendedVirtual", ctypes.c_ulonglong)]


def _windows_available():
    if sys.platform != "win32":
        return None
    status = _MemoryStatusEx()
    status.dwLength = ctypes.sizeof(_MemoryStatusEx)
    if not ctypes.windll.kernel32.GlobalMemoryStatusEx(ctypes.byref(status)):
        return None
    return status.ullAvailPhys


class _VmStatistics64(ctypes.Structure):  # macOS' vm_statistics64 (mach/vm_statistics.h)
    _fields_ = [("free_count", ctypes.c_uint32), ("active_count", ctypes.c_uint32),
                ("inactive_count", ctypes.c_uint32), ("wire_count", ctypes.c_uint32),
                ("zero_fill_count", ctypes.c_uint64), ("reactivations", ctypes.c_uint64),
                ("pageins", ctypes.c_uint64), ("pageouts", ctypes.c_uint64), ("faults", ctypes.c_uint64),
                ("cow_faults", ctypes.c_uint64), ("lookups", ctypes.c_uint64), ("hits", ctypes.c_uint64),
                ("purges", ctypes.c_uint64), ("purgeable_count", ctypes.c_uint32),
                ("speculative_count", ctypes.c_uint32), ("decompressions", ctypes.c_uint64),
                ("compressions", ctypes.c_uint64), ("swapins", ctypes.c_uint64), ("swapouts", ctypes.c_uint64),
                ("compressor_page_count", ctypes.c_uint32), ("throttled_count", ctypes.c_uint32),
                ("external_page_count", ctypes.c_uint32), ("internal_page_count", ctypes.c_uint32),
                ("total_uncompressed_pages_in_compressor", ctypes.c_uint64)]


def _macos_available():
    if sys.platform != "darwin":
        return None
    libc = ctypes.CDLL("/usr/lib/libSystem.B.dylib")
    libc.mach_host_self.restype = ctypes.c_uint32
    stats = _VmStatistics64()
    count = ctypes.c_uint32(ctypes.sizeof(stats) // 4)  # HOST_VM_INFO64_COUNT, in natural_t
    HOST_VM_INFO64 = 4
    if libc.host_statistics64(libc.mach_host_self(), HOST_VM_INFO64, ctypes.byref(stats), ctypes.byref(count)):
        return None
    pages = stats.free_count + stats.inactive_count + stats.speculative_count + stats.purgeable_count
    return pages * os.sysconf("SC_PAGE_SIZE")


def resident_bytes():
    """The process's resident memory now (Linux, Windows, macOS), or None."""
    try:
        if sys.platform.startswith("linux"):
            with open("/proc/self/statm") as f:
                return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
        if sys.platform == "win32":
            return _windows_resident()
        if sys.platform == "darwin":
            return _macos_resident()
    except (OSError, ValueError, AttributeError):
        return None
    return None


class _ProcessMemoryCounters(ctypes.Structure):  # Windows' PROCESS_MEMORY_COUNTERS
    _fields_ = [("cb", ctypes.c_ulong), ("PageFaultCount", ctypes.c_ulong),
                ("PeakWorkingSetSize", ctypes.c_size_t), ("WorkingSetSize", ctypes.c_size_t),
                ("QuotaPeakPagedPoolUsage", ctypes.c_size_t), ("QuotaPagedPoolUsage", ctypes.c_size_t),
                ("QuotaPeakNonPagedPoolUsage", ctypes.c_size_t), ("QuotaNonPagedPoolUsage", ctypes.c_size_t),
                ("PagefileUsage", ctypes.c_size_t), ("PeakPagefileUsage", ctypes.c_size_t)]


def _windows_resident():
    counters = _ProcessMemoryCounters()
    counters.cb = ctypes.sizeof(counters)
    kernel32 = ctypes.windll.kernel32
    kernel32.GetCurrentProcess.restype = ctypes.c_void_p
    if not ctypes.windll.psapi.GetProcessMemoryInfo(ctypes.c_void_p(kernel32.GetCurrentProcess()),
                                                    ctypes.byref(counters), counters.cb):
        return None
    return counters.WorkingSetSize


class _MachTaskBasicInfo(ctypes.Structure):  # macOS' mach_task_basic_info
    _fields_ = [("virtual_size", ctypes.c_uint64), ("resident_size", ctypes.c_uint64),
                ("resident_size_max", ctypes.c_uint64), ("user_time", ctypes.c_uint64),
                ("system_time", ctypes.c_uint64), ("policy", ctypes.c_int32), ("suspend_count", ctypes.c_int32)]


def _macos_resident():
    libc = ctypes.CDLL("/usr/lib/libSystem.B.dylib")
    libc.mach_task_self.restype = ctypes.c_uint32
    info = _MachTaskBasicInfo()
    count = ctypes.c_uint32(ctypes.sizeof(info) // 4)
    MACH_TASK_BASIC_INFO = 20
    if libc.task_info(libc.mach_task_self(), MACH_TASK_BASIC_INFO, ctypes.byref(info), ctypes.byref(count)):
        return None
    return info.resident_size


def _glibc_trim():
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc (musl has no malloc_trim)
        return None


_trim = _glibc_trim()


RELEASE_MIN = 32 << 20  # below this, trimming costs more time (~1 ms a call) than it saves


def release_free(freed=None):
    """Hand memory freed inside the process back to the system (when `freed`, the bytes
    just freed, is None or large). glibc keeps freed blocks of its heaps (one per thread
    that allocates) for reuse; when many chunk results are freed while their merged copy
    comes from fresh pages, the process would otherwise hold both."""
    if _trim is not None and (freed is None or freed >= RELEASE_MIN):
        _trim(0)


def _status_kib(*keys):
    got = {}
    with open(_STATUS) as f:
        for line in f:
            key = line.split(":", 1)[0]
            if key in keys:
                got[key] = int(line.split()[1])
    return [got[k] for k in keys]


class _Sampler:
    """The peak of resident_bytes() over time, read every SAMPLE_SECONDS on a thread of its
    own: where the kernel keeps no resettable high-water mark (Windows, macOS). A peak
    shorter than the interval can be missed; the bake's arrays live far longer."""
    SAMPLE_SECONDS = 0.02

    def __init__(self):
        import threading
        self.start = resident_bytes()
        self.high = self.start
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.wait(self.SAMPLE_SECONDS):
            self.sample()

    def sample(self):
        now = resident_bytes()
        if now is not None and now > self.high:
            self.high = now

    def read(self):
        self.sample()
        return max(0, self.high - self.start)

    def stop(self):
        self._stop.set()
        self._thread.join()


class PeakMemory:
    """The peak of the process's memory above its level at entry, over a with block: `.bytes`.

    On Linux, the kernel's resident high-water mark, reset at entry (writing 5 to
    /proc/self/clear_refs): it counts everything, Embree's BVH and Python objects included,
    and costs nothing while the bake runs. On Windows and macOS, the resident size sampled
    on a thread every 20 ms (_Sampler): everything counted too, for about nothing. Where
    neither can be read, tracemalloc, which sees Python's and NumPy's allocations only and
    slows the bake, since it hooks every allocation.
    Memory the process freed earlier but still holds is reused without being counted: for
    the whole figure in a process that has done other work, call release_free() first
    (not done here, since the bake would then have to fault its pages in afresh, which
    slows it).
    Two bakes running at once in one process share the kernel's mark: each then reports
    the larger peak."""

    def __init__(self, sampled=False):
        self._sampled = sampled  # the sampling way even where the kernel's mark is there (tests)

    def __enter__(self):
        self.bytes = 0
        self._kernel = False
        self._sampler = None
        try:
            if self._sampled:
                raise OSError("sampling asked for")
            with open(_CLEAR_REFS, "w") as f:
                f.write("5")
            (self._start,) = _status_kib("VmRSS")
            self._kernel = True
        except (OSError, ValueError, KeyError):
            if resident_bytes() is not None:
                self._sampler = _Sampler()
                return self
            self._tracing = tracemalloc.is_tracing()
            if not self._tracing:
                tracemalloc.start()
            tracemalloc.reset_peak()
            self._start = tracemalloc.get_traced_memory()[0]
        return self

    def read(self):
        """The peak so far, in bytes."""
        if self._kernel:
            (high,) = _status_kib("VmHWM")
            return max(0, high - self._start) * 1024
        if self._sampler is not None:
            return self._sampler.read()
        return max(0, tracemalloc.get_traced_memory()[1] - self._start)

    def __exit__(self, *exc):
        self.bytes = self.read()
        if self._sampler is not None:
            self._sampler.stop()
        elif not self._kernel and not self._tracing:
            tracemalloc.stop()
        return False
