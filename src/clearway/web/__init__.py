"""The Streamlit web app (extra ``web``): live camera and upload modes over the same Pipeline.

Nothing here imports streamlit at package import; ``clearway web`` starts ``app.py``.
"""
