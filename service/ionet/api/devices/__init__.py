"""Each device's poses over HTTP: GET /v1/devices/{id}/poses and the /v1/watch socket."""
