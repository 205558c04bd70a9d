"""``python -m tune`` and the ``wmr-tune`` script: the command line (:mod:`tune.commands`) under
the interrupt contract of :func:`tune.interrupts.run`.

Guarded by ``__name__``: a Dask LocalCluster starts its workers by spawning interpreters that
import the parent's main module, and they must not run the command line again."""


def main() -> None:
    """Run the command line on ``sys.argv`` and exit with its status."""
    from tune.interrupts import run

    def command_line() -> int:
        from tune.commands import main as parse_and_run

        return parse_and_run()

    run(command_line)


if __name__ == "__main__":
    main()
