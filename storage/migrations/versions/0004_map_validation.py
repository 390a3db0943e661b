"""map_versions.status, reason and source_key: maps are validated in a worker, as logs are, so a version
is recorded as `received` before its lane graph (blob_key) and its format exist. Versions from before
were validated at upload: they are `valid`.

Revision ID: 0004
Revises: 0003
"""

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("map_versions") as batch:
        batch.add_column(sa.Column("status", sa.String(16), nullable=False, server_default="valid"))
        batch.add_column(sa.Column("reason", sa.Text(), nullable=True))
        batch.add_column(sa.Column("source_key", sa.String(512), nullable=True))
        batch.alter_column("blob_key", existing_type=sa.String(512), nullable=True)
        batch.alter_column("source_format", existing_type=sa.String(32), nullable=True)


def downgrade() -> None:
    op.execute("DELETE FROM map_versions WHERE status != 'valid'")
    with op.batch_alter_table("map_versions") as batch:
        batch.alter_column("source_format", existing_type=sa.String(32), nullable=False)
        batch.alter_column("blob_key", existing_type=sa.String(512), nullable=False)
        batch.drop_column("source_key")
        batch.drop_column("reason")
        batch.drop_column("status")
