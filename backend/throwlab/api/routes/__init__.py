"""Routes by domain; each handler only parses, calls one service function and shapes the answer."""
