"""The renderer's errors: RenderError for what the machine lacks (a Vulkan driver, a display),
and `usage_error` for bad user input, which the command line reports in one line."""

from __future__ import annotations


class RenderError(RuntimeError):
    """Rendering cannot run here (no Vulkan driver, no display, unwritable output)."""


class NoVulkanError(RenderError):
    """GGUI found no Vulkan driver; the message says what to install."""


class NoDisplayError(RenderError):
    """A live window was asked for on a machine without a desktop session."""


def usage_error(message: str) -> Exception:
    """The exception for bad user input (an option's value): the CLI's UsageError.

    Imported here, at raise time, because cli.py imports this package: a module-level
    import would be a cycle."""
    from ..errors import UsageError

    return UsageError(message)
