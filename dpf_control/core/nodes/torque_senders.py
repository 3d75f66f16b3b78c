"""Who drives the robot: the senders of the torque commands that arrive (pure, no ROS).

A second publisher on the controller's ``wheel_torques`` is a second controller only if its
commands arrive: a tool that only advertised the topic, or a ``dpf_bag play`` that is idle,
publishes nothing. So the controller node, while the graph shows more than one publisher,
listens to the topic and tells the senders apart (:class:`SenderTally`): a stamped command
names its sender in the layout label (``stamp=... from=<sender>``,
:func:`dpf_control.bags.cdr.decode_wheel_command`); one without a stamp is another sender
unless it is one the node sent itself (its zero torque on ``deactivate``).
"""

from __future__ import annotations


class SenderTally:
    """The senders of the commands seen since the last :meth:`clear`, ``own`` (the node's
    sender name) left out."""

    def __init__(self, own: str) -> None:
        self.own = own
        self.others: set[str] = set()
        """Named senders other than ``own``."""
        self.unnamed = 0
        """Commands without a sender that the node did not send."""
        self._own_unnamed = 0   # the node's own commands without a sender, not seen yet

    def sent_unnamed(self) -> None:
        """The node sent a command without a sender (it will be seen too)."""
        self._own_unnamed += 1

    def seen(self, sender: str | None) -> None:
        """A command arrived from ``sender`` (``None``: it names none)."""
        if sender is None:
            if self._own_unnamed:
                self._own_unnamed -= 1
            else:
                self.unnamed += 1
        elif sender != self.own:
            self.others.add(sender)

    @property
    def count(self) -> int:
        """Senders whose commands arrived, the node included (1: only the node)."""
        return 1 + len(self.others) + (1 if self.unnamed else 0)

    def names(self) -> list[str]:
        """The other senders, sorted (``'(unnamed)'`` for commands without a sender)."""
        return sorted(self.others) + (['(unnamed)'] if self.unnamed else [])

    def clear(self) -> None:
        """A new report window."""
        self.others.clear()
        self.unnamed = 0
