"""The box's HTTP API and phone viewer (docs/http-api.md)."""
from appliance.http.app import create_app
from appliance.http.server import MoltServer, ServerThread, request_stop

__all__ = ["create_app", "MoltServer", "ServerThread", "request_stop"]
