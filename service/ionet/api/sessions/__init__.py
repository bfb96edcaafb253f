"""A device's stream session, whatever carries it (WebSocket or HTTP pushes): the tracker,
its bounded outbox, its fair share of windows, and each device's pose log."""
