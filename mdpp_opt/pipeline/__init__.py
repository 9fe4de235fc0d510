"""The one pipeline every command and library entry plans through."""
