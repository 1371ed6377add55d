"""One ``main()`` for every node: arguments, start-up checks, init, clean SIGINT/SIGTERM.

In order: ``--help`` (printed from the parameter table, before DDS starts); the command line
and environment are judged (:mod:`~particle_sim.ros.ros_args`); shared memory that dead Fast
DDS processes left is removed (:mod:`~particle_sim.transport.shm_cleanup`); the process is
tuned; rclpy starts; the node is built; a watch for a second node with our name starts
(:mod:`~particle_sim.ros.name_clash`); then the node spins until a signal.

A start-up mistake (a bad argument, file, name or parameter) is one line,
``<prog>: error: <what>: <why>``, and exit status 2, never a traceback.
"""

import contextlib
import os
import signal
import sys
import tempfile
import threading

from particle_sim.ros import cli_help, ros_args
from particle_sim.ros.errors import StartupError
from particle_sim.transport import shm_cleanup
from particle_sim.transport.tuning import freeze_startup_objects, tune_process


def _fail(prog, message):
    text = ' '.join(str(message).split())
    print(f'{prog}: error: {text}', file=sys.stderr, flush=True)
    return 2


@contextlib.contextmanager
def _stderr_held():
    """Hold back what C libraries write to stderr; the caller replays or drops it.

    rcl logs "Failed to parse global arguments" (and more) before raising; the one line we
    print says it better. Yields a list that receives the held text.
    """
    held = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield held
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            held.append(tmp.read().decode(errors='replace'))


def _startup_errors():
    """The exception types that mean the user's configuration cannot work."""
    from rclpy.exceptions import NameValidationException, ParameterException
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    return (StartupError, ValueError, ParameterException, NameValidationException,
            _rclpy.RCLError)


def _check_plain(plain, positional, options=()):
    """Our executables take only ``--ros-args`` (and ``positional`` bare arguments and the
    flags in ``options``)."""
    flags = [a for a in plain if a.startswith('-') and a not in options]
    bare = [a for a in plain if not a.startswith('-')]
    if flags:
        raise ros_args.ArgumentError(
            f'unknown option {flags[0]}: parameters go after --ros-args, as -p NAME:=VALUE '
            '(see --help)')
    if len(bare) > positional:
        raise ros_args.ArgumentError(
            f"unexpected argument '{bare[positional]}': parameters go after --ros-args, as "
            '-p NAME:=VALUE (see --help)')


def run(make_node, args=None, executor_factory=None, on_stop=None, until=None,
        profile='large', switch_interval=None, specs=(), summary='', usage=None, notes='',
        positional=0, options=()):
    """Create the node with ``make_node()`` and spin it until SIGINT or SIGTERM.

    ``make_node`` may raise :class:`StartupError` (or ``ValueError``) for bad configuration;
    rclpy's name, parameter and rcl errors are caught too. The message is printed without a
    traceback and the exit status is 2. Returns the exit status (0 after ``--help``).
    ``on_stop(node)`` runs after spinning stops and before the node is destroyed.
    ``until(node)``, when given, is polled while spinning; a truthy result stops the node too.
    ``profile`` is the node's role for its Fast DDS profile: large, reader or udp (dds.py);
    ``switch_interval`` [s], when given, replaces the interpreter's GIL switch interval.
    ``specs``, ``summary``, ``usage`` and ``notes`` make the ``--help`` text; ``positional``
    is how many bare arguments the executable takes (the player's bag), ``options`` the flags
    it reads itself (the player's ``--skip-corrupt``).
    """
    argv = list(sys.argv if args is None else args)
    prog = os.path.basename(argv[0]) if argv else 'node'
    plain, ros = ros_args.split(argv[1:])
    if cli_help.wants_help(plain):
        sys.stdout.write(cli_help.format_help(prog, summary, specs, usage, notes))
        return 0
    try:
        _check_plain(plain, positional, options)
        ros_args.check_environment(os.environ)
        ros_args.check(ros)
    except ros_args.ArgumentError as e:
        return _fail(prog, e)
    # Before any participant exists: what dead processes left in /dev/shm.
    cleanup = shm_cleanup.clean() if os.environ.get('PARTICLE_SIM_SHM_CLEANUP', '1') != '0' \
        else shm_cleanup.Cleanup()
    # Every process-wide setting, before rclpy starts (transport/tuning.py).
    tuning = tune_process(role=profile, switch_interval=switch_interval)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from particle_sim.ros.name_clash import NameClashWatch

    try:
        with _stderr_held() as held:
            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as e:  # noqa: BLE001 - rclpy.init fails only on arguments/environment
        return _fail(prog, ros_args.explain(e))
    sys.stderr.write(held[0])  # rcl's warnings of a successful init
    stop = threading.Event()

    def request_stop(signum, _frame):
        stop.set()

    old = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        try:
            node = make_node()
        except _startup_errors() as e:
            if isinstance(e, (StartupError, ValueError)):
                return _fail(prog, e)
            return _fail(prog, ros_args.explain(e))
        log = node.get_logger()
        if cleanup.describe():
            log.info(cleanup.describe())
        log.info(tuning.describe())
        watch = NameClashWatch(node)
        executor = executor_factory() if executor_factory else SingleThreadedExecutor()
        executor.add_node(node)
        freeze_startup_objects()
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
            if until is not None and until(node):
                break
        watch.cancel()
        if on_stop is not None:
            on_stop(node)
        executor.shutdown(timeout_sec=1.0)
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)
