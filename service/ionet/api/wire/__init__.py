"""The client-facing formats: text and binary messages (protocol.py), the binary layout
(layout.py), which the Python client and the phone page write byte for byte."""
