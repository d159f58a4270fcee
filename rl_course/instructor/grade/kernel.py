"""One submission's kernel: start it, run a cell with a time limit, interrupt it, shut it down.

It talks to the kernel through jupyter_client's blocking client, whose sockets are
polled for each message. (A client on an asyncio event loop waits for the socket's
file descriptor to wake it instead; on a loaded machine that wake-up was seen to be
missed, with the reply already in the socket, and the cell then waited out the
whole time limit.)
"""

from __future__ import annotations

import queue
from dataclasses import dataclass, field
from pathlib import Path
from time import monotonic

from jupyter_client.manager import start_new_kernel

POLL_SECONDS = 0.2  # how often a waiting cell looks whether the kernel is still alive
IOPUB_SECONDS = 60  # how long the outputs may lag behind the reply that ends a cell


@dataclass
class CellRun:
    """What running one cell gave: its outputs, as a notebook stores them, and how it ended."""

    outputs: list[dict] = field(default_factory=list)  # its "stream" and "error" outputs, in order
    ended: str = "reply"  # "reply" (the kernel answered), "time limit" or "dead kernel"


class Kernel:
    """A Python kernel started in ``folder`` with the environment ``env``; a context manager that
    shuts the kernel down on leaving, whatever happened."""

    def __init__(self, folder: Path, env: dict[str, str], startup_seconds: float):
        self.manager, self.client = start_new_kernel(kernel_name="python3", startup_timeout=startup_seconds,
                                                     cwd=str(folder), env=env)

    def __enter__(self) -> Kernel:
        return self

    def __exit__(self, *_) -> None:
        self.client.stop_channels()
        self.manager.shutdown_kernel(now=True)

    def run(self, source: str, seconds: float) -> CellRun:
        """Run ``source`` as one cell; wait at most ``seconds`` for the kernel's reply."""
        request = self.client.execute(source, allow_stdin=False, stop_on_error=False)
        deadline, run = monotonic() + seconds, CellRun()
        replied_at, idle = None, False
        while replied_at is None or (not idle and monotonic() < replied_at + IOPUB_SECONDS):
            if replied_at is None and monotonic() > deadline:
                run.ended = "time limit"
                return run
            try:
                message = self.client.get_iopub_msg(timeout=POLL_SECONDS)
            except queue.Empty:
                if not self.manager.is_alive():
                    run.ended = "dead kernel"
                    return run
            else:
                if message["parent_header"].get("msg_id") == request:
                    kind, content = message["msg_type"], message["content"]
                    if kind in ("stream", "error"):
                        run.outputs.append({"output_type": kind, **content})
                    elif kind == "status" and content["execution_state"] == "idle":
                        idle = True
            while replied_at is None:  # the replies that have come; a reply to an earlier request is dropped
                try:
                    reply = self.client.get_shell_msg(timeout=0)
                except queue.Empty:
                    break
                if reply["parent_header"].get("msg_id") == request:
                    replied_at = monotonic()
        return run

    def interrupt(self) -> None:
        """Stop the running cell (KeyboardInterrupt in the kernel), as Jupyter's stop button does."""
        self.manager.interrupt_kernel()
