"""bundle release channels: append-only channel events

Revision ID: 0002
Revises: 0001
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "bundle_channel_events",
        sa.Column("seq", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("area_id", sa.String(length=32), nullable=False),
        sa.Column("bundle_id", sa.String(length=32), nullable=False),
        sa.Column("channel", sa.String(length=16), nullable=False),
        sa.Column("action", sa.String(length=32), nullable=False),
        sa.Column("reason", sa.Text(), nullable=False),
        sa.Column("actor", sa.String(length=64), nullable=False),
        sa.Column("at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(["area_id"], ["areas.id"]),
        sa.ForeignKeyConstraint(["bundle_id"], ["bundles.id"]),
        sa.PrimaryKeyConstraint("seq"),
    )
    with op.batch_alter_table("bundle_channel_events", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_bundle_channel_events_area_id"), ["area_id"], unique=False)
    # Areas that already have bundles keep serving their newest one: it becomes their stable bundle,
    # and later bundles are compared with it instead of being promoted as "the first".
    op.execute(
        "INSERT INTO bundle_channel_events (area_id, bundle_id, channel, action, reason, actor, at) "
        "SELECT b.area_id, b.id, 'stable', 'promoted', 'the newest bundle when release channels were introduced', "
        "'migration', b.created_at FROM bundles b "
        "WHERE b.version = (SELECT MAX(b2.version) FROM bundles b2 WHERE b2.area_id = b.area_id)"
    )


def downgrade() -> None:
    with op.batch_alter_table("bundle_channel_events", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_bundle_channel_events_area_id"))
    op.drop_table("bundle_channel_events")
