"""First runs: compile the kernels on every core, and say so once on stderr."""

import sys

#: First-run compile time of the kernels a command needs on 2 idle cores: the first demo
#: on an empty numba cache took 21 s on the Xeon VM of docs/performance.rst (52 s before
#: issue 14; benchmarks/bench_cold_start.py); slower CPUs take longer, hence "about".
COMPILE_SECONDS = 25


def _compile_notice():
    return (
        f"ihgmm: compiling kernels, first run only, about {COMPILE_SECONDS} s "
        "(`ihgmm warmup` does it ahead of time)"
    )


def compile_if_cold(args):
    """On a cold cache, compile the depth-to-model kernels on every core (a speed-up only).

    The commands that turn depth images into models call it once their input is
    read and checked, just before the first kernel runs, so that a wrong path or
    option fails at once.
    """
    from ..warmup import warm_up_if_cold

    listener = getattr(args, "compile_listener", None)
    if listener is not None:
        announce = listener.say  # once, with the listener's own notice
    else:

        def announce():
            print(_compile_notice(), file=sys.stderr, flush=True)

    try:
        warm_up_if_cold(announce=announce)
    except Exception:  # noqa: BLE001 - a speed-up only: the kernels compile on first use
        pass


def _announce_compilation():
    """Say once on stderr when numba starts compiling a kernel of this package.

    Returns the listener (to unregister), or None when numba's event API is missing.
    """
    from .._compat import numba_event_module

    event = numba_event_module()
    if event is None:
        return None

    class Once(event.Listener):
        said = False

        def say(self):
            if not self.said:
                self.said = True
                print(_compile_notice(), file=sys.stderr, flush=True)

        def on_start(self, ev):
            func = getattr(ev.data.get("dispatcher"), "py_func", None)
            if getattr(func, "__module__", "").startswith("sklearn_ihgmm"):
                self.say()

        def on_end(self, ev):
            pass

    listener = Once()
    event.register("numba:compile", listener)
    return listener
