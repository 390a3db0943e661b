"""map_versions.import_options: how the upload is read (strict or tolerant, its projection)

Revision ID: 0006
Revises: 0005
"""

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("map_versions") as batch:
        batch.add_column(sa.Column("import_options", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("map_versions") as batch:
        batch.drop_column("import_options")
