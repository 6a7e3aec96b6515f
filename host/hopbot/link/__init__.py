"""The serial link to the board (client.py: framing, client, transport).

The client's names are re-exported so ``from hopbot import link`` reads as
the protocol: ``link.Client``, ``link.CMD_STATUS``, ``link.LinkError``.
"""

from hopbot.link.client import *  # noqa: F401,F403
