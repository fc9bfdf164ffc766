// SPDX-License-Identifier: GPL-3.0-or-later
#include "archive_dialogs.h"

#include <QCheckBox>
#include <QColor>
#include <QComboBox>
#include <QFileDialog>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QHeaderView>
#include <QLabel>
#include <QLineEdit>
#include <QMessageBox>
#include <QPushButton>
#include <QSignalBlocker>
#include <QTableWidget>
#include <QVBoxLayout>

#include "geoyolo_slam/io/atomic_file.h"

namespace geoyolo::rviz_panel {

namespace {

QLabel* errorLabel() {
  auto* l = new QLabel;
  l->setWordWrap(true);
  l->setStyleSheet("color: #d04040");
  return l;
}

QTableWidget* table(const QStringList& headers) {
  auto* t = new QTableWidget(0, headers.size());
  t->setHorizontalHeaderLabels(headers);
  t->setEditTriggers(QAbstractItemView::NoEditTriggers);
  t->setSelectionBehavior(QAbstractItemView::SelectRows);
  t->setSelectionMode(QAbstractItemView::SingleSelection);
  t->verticalHeader()->setVisible(false);
  t->horizontalHeader()->setStretchLastSection(true);
  return t;
}

void setRow(QTableWidget* t, int row, const QStringList& cells) {
  for (int c = 0; c < cells.size(); ++c) t->setItem(row, c, new QTableWidgetItem(cells[c]));
}

QString q(const std::string& s) { return QString::fromStdString(s); }

QString bytesText(int64_t b) {
  if (b < 1000 * 1000) return QString::number(b / 1e3, 'f', 1) + " kB";
  if (b < 1000LL * 1000 * 1000) return QString::number(b / 1e6, 'f', 1) + " MB";
  return QString::number(b / 1e9, 'f', 2) + " GB";
}

}  // namespace

// ---------------------------------------------------------------------------
LoginDialog::LoginDialog(ArchiveLink& link, QWidget* parent) : QDialog(parent), link_(link) {
  setWindowTitle("GeoYOLO archive: log in");
  name_ = new QLineEdit;
  password_ = new QLineEdit;
  password_->setEchoMode(QLineEdit::Password);
  auto* form = new QFormLayout;
  form->addRow("Archive", new QLabel(q(link.folder())));
  form->addRow("Account", name_);
  form->addRow("Password", password_);
  auto* login = new QPushButton("Log in");
  login->setDefault(true);
  auto* create = new QPushButton("Register");
  create->setToolTip("a new account: the archive's first becomes its administrator, later ones viewers");
  auto* cancel = new QPushButton("Cancel");
  auto* buttons = new QHBoxLayout;
  buttons->addWidget(login);
  buttons->addWidget(create);
  buttons->addStretch();
  buttons->addWidget(cancel);
  error_ = errorLabel();
  auto* layout = new QVBoxLayout(this);
  layout->addLayout(form);
  layout->addWidget(error_);
  layout->addLayout(buttons);
  connect(login, &QPushButton::clicked, this, &LoginDialog::logIn);
  connect(create, &QPushButton::clicked, this, &LoginDialog::registerAccount);
  connect(cancel, &QPushButton::clicked, this, &QDialog::reject);
}

void LoginDialog::fill(const QString& name, const QString& password) {
  name_->setText(name);
  password_->setText(password);
}
QString LoginDialog::errorText() const { return error_->text(); }
void LoginDialog::logIn() { attempt(false); }
void LoginDialog::registerAccount() { attempt(true); }

void LoginDialog::attempt(bool create) {
  const std::string name = name_->text().toStdString(), password = password_->text().toStdString();
  password_->clear();  // the clear password does not outlive the attempt in the widget
  try {
    if (create) {
      link_.registerAccount(name, password);
    } else {
      link_.login(name, password);
    }
    error_->clear();
    accept();
  } catch (const std::exception& e) {
    error_->setText(e.what());
  }
}

// ---------------------------------------------------------------------------
RunsDialog::RunsDialog(ArchiveLink& link, QWidget* parent) : QDialog(parent), link_(link) {
  setWindowTitle("GeoYOLO archive: runs");
  resize(900, 360);
  table_ = table({"id", "status", "started (UTC)", "mode", "account", "ATE m", "outputs", "dataset"});
  trash_ = new QCheckBox("show the trash");
  auto* remove = new QPushButton("Delete (to the trash)");
  remove->setEnabled(link.session() && link.session()->role == archive::Role::Administrator);
  remove->setToolTip("administrators only");
  auto* empty = new QPushButton("Empty the trash");
  empty->setEnabled(remove->isEnabled());
  empty->setToolTip("administrators only: removes the files of the deleted runs and maps");
  auto* close = new QPushButton("Close");
  error_ = errorLabel();
  auto* buttons = new QHBoxLayout;
  buttons->addWidget(trash_);
  buttons->addStretch();
  buttons->addWidget(remove);
  buttons->addWidget(empty);
  buttons->addWidget(close);
  auto* layout = new QVBoxLayout(this);
  layout->addWidget(table_);
  layout->addWidget(error_);
  layout->addLayout(buttons);
  connect(trash_, &QCheckBox::toggled, this, &RunsDialog::refresh);
  connect(remove, &QPushButton::clicked, this, &RunsDialog::deleteSelected);
  connect(empty, &QPushButton::clicked, this, &RunsDialog::emptyTrash);
  connect(close, &QPushButton::clicked, this, &QDialog::accept);
  refresh();
}

int RunsDialog::rows() const { return table_->rowCount(); }
QString RunsDialog::errorText() const { return error_->text(); }

void RunsDialog::refresh() {
  table_->setRowCount(0);
  try {
    const std::vector<archive::RunRecord> runs = link_.runs(trash_->isChecked());
    table_->setRowCount(static_cast<int>(runs.size()));
    for (size_t i = 0; i < runs.size(); ++i) {
      const archive::RunRecord& r = runs[i];
      int64_t bytes = 0;
      for (const archive::OutputFile& f : r.outputs) bytes += f.size_bytes;
      setRow(table_, static_cast<int>(i),
             {QString::number(r.id), q(r.status) + (r.trashed ? " (trash)" : ""),
              q(archive::formatUtc(r.started_ms)).left(19), q(r.start.mode), q(r.account),
              r.ate_m ? QString::number(*r.ate_m, 'f', 4) : "-", bytesText(bytes),
              q(r.start.dataset)});
    }
    table_->resizeColumnsToContents();
    error_->clear();
  } catch (const std::exception& e) {
    error_->setText(e.what());
  }
}

void RunsDialog::deleteSelected() {
  const int row = table_->currentRow();
  if (row < 0) {
    error_->setText("choose a run first");
    return;
  }
  const int64_t id = table_->item(row, 0)->text().toLongLong();
  if (QMessageBox::question(this, "Delete run", QString("Move run %1 and its outputs to the trash?").arg(id)) !=
      QMessageBox::Yes) {
    return;
  }
  try {
    link_.deleteRun(id);
    refresh();
  } catch (const std::exception& e) {
    error_->setText(e.what());
  }
}

void RunsDialog::emptyTrash() {
  if (QMessageBox::question(this, "Empty the trash", "Remove the files of every deleted run and map for good?") !=
      QMessageBox::Yes) {
    return;
  }
  try {
    const int n = link_.emptyTrash();
    refresh();
    error_->setText(QString("%1 items removed from the trash").arg(n));
  } catch (const std::exception& e) {
    error_->setText(e.what());
  }
}

// ---------------------------------------------------------------------------
AccountsDialog::AccountsDialog(ArchiveLink& link, QWidget* parent) : QDialog(parent), link_(link) {
  setWindowTitle("GeoYOLO archive: accounts");
  resize(640, 380);
  table_ = table({"id", "account", "role", "state", "failed logins"});
  name_ = new QLineEdit;
  name_->setPlaceholderText("account");
  password_ = new QLineEdit;
  password_->setEchoMode(QLineEdit::Password);
  password_->setPlaceholderText("password (create, reset)");
  role_ = new QComboBox;
  for (const char* r : {"viewer", "operator", "administrator"}) role_->addItem(r);
  auto* fields = new QHBoxLayout;
  fields->addWidget(name_);
  fields->addWidget(password_);
  fields->addWidget(role_);
  auto* create = new QPushButton("Create");
  auto* toggle = new QPushButton("Disable / enable");
  auto* reset = new QPushButton("Reset password");
  auto* role = new QPushButton("Set role");
  auto* close = new QPushButton("Close");
  auto* buttons = new QHBoxLayout;
  for (QPushButton* b : {create, toggle, reset, role}) buttons->addWidget(b);
  buttons->addStretch();
  buttons->addWidget(close);
  error_ = errorLabel();
  auto* layout = new QVBoxLayout(this);
  layout->addWidget(table_);
  layout->addLayout(fields);
  layout->addWidget(error_);
  layout->addLayout(buttons);
  // A click fills the fields; not the table's own current cell (set when it takes the focus).
  connect(table_, &QTableWidget::cellClicked, this, [this](int row, int) {
    if (row >= 0 && table_->item(row, 1)) {
      name_->setText(table_->item(row, 1)->text());
      role_->setCurrentText(table_->item(row, 2)->text());
    }
  });
  connect(create, &QPushButton::clicked, this, &AccountsDialog::create);
  connect(toggle, &QPushButton::clicked, this, &AccountsDialog::toggleDisabled);
  connect(reset, &QPushButton::clicked, this, &AccountsDialog::resetPassword);
  connect(role, &QPushButton::clicked, this, &AccountsDialog::changeRole);
  connect(close, &QPushButton::clicked, this, &QDialog::accept);
  refresh();
}

int AccountsDialog::rows() const { return table_->rowCount(); }
QString AccountsDialog::errorText() const { return error_->text(); }

void AccountsDialog::fill(const QString& name, const QString& password, const QString& role) {
  name_->setText(name);
  password_->setText(password);
  role_->setCurrentText(role);
}

void AccountsDialog::refresh() {
  const QSignalBlocker quiet(table_);  // refilling the table must not overwrite the fields being edited
  table_->setRowCount(0);
  try {
    const std::vector<archive::AccountInfo> accounts = link_.accounts();
    table_->setRowCount(static_cast<int>(accounts.size()));
    for (size_t i = 0; i < accounts.size(); ++i) {
      const archive::AccountInfo& a = accounts[i];
      setRow(table_, static_cast<int>(i),
             {QString::number(a.id), q(a.name), q(archive::roleName(a.role)), a.disabled ? "disabled" : "active",
              QString::number(a.failed_logins)});
    }
    table_->resizeColumnsToContents();
  } catch (const std::exception& e) {
    error_->setText(e.what());
  }
}

void AccountsDialog::attempt(const std::function<void()>& action) {
  try {
    action();
    error_->clear();
    refresh();
  } catch (const std::exception& e) {
    error_->setText(e.what());
  }
  password_->clear();  // the clear password does not outlive the attempt in the widget
}

void AccountsDialog::create() {
  attempt([this] {
    link_.createAccount(name_->text().toStdString(), password_->text().toStdString(),
                        archive::parseRole(role_->currentText().toStdString()));
  });
}

void AccountsDialog::toggleDisabled() {
  attempt([this] {
    const std::string name = name_->text().toStdString();
    bool disabled = false;
    for (const archive::AccountInfo& a : link_.accounts()) {
      if (a.name == name) disabled = a.disabled;
    }
    link_.setDisabled(name, !disabled);
  });
}

void AccountsDialog::resetPassword() {
  attempt([this] { link_.resetPassword(name_->text().toStdString(), password_->text().toStdString()); });
}

void AccountsDialog::changeRole() {
  attempt([this] {
    link_.setRole(name_->text().toStdString(), archive::parseRole(role_->currentText().toStdString()));
  });
}

// ---------------------------------------------------------------------------
AuditDialog::AuditDialog(ArchiveLink& link, QWidget* parent) : QDialog(parent), link_(link) {
  setWindowTitle("GeoYOLO archive: audit log");
  resize(1000, 420);
  since_ = new QLineEdit;
  since_->setPlaceholderText("2026-12-21 or 2026-12-21T04:35 (UTC)");
  account_ = new QLineEdit;
  account_->setPlaceholderText("any");
  action_ = new QLineEdit;
  action_->setPlaceholderText("any (login_failed, run_start, map_delete, ...)");
  auto* apply = new QPushButton("Apply");
  auto* filters = new QHBoxLayout;
  filters->addWidget(new QLabel("since"));
  filters->addWidget(since_);
  filters->addWidget(new QLabel("account"));
  filters->addWidget(account_);
  filters->addWidget(new QLabel("action"));
  filters->addWidget(action_);
  filters->addWidget(apply);
  table_ = table({"time (UTC)", "level", "component", "thread", "action", "account", "object", "detail"});
  error_ = errorLabel();
  auto* csv = new QPushButton("Export CSV...");
  auto* close = new QPushButton("Close");
  auto* buttons = new QHBoxLayout;
  buttons->addStretch();
  buttons->addWidget(csv);
  buttons->addWidget(close);
  auto* layout = new QVBoxLayout(this);
  layout->addLayout(filters);
  layout->addWidget(table_);
  layout->addWidget(error_);
  layout->addLayout(buttons);
  connect(apply, &QPushButton::clicked, this, &AuditDialog::refresh);
  for (QLineEdit* e : {since_, account_, action_}) connect(e, &QLineEdit::returnPressed, this, &AuditDialog::refresh);
  connect(csv, &QPushButton::clicked, this, &AuditDialog::browseExport);
  connect(close, &QPushButton::clicked, this, &QDialog::accept);
  refresh();
}

int AuditDialog::rows() const { return table_->rowCount(); }
QString AuditDialog::errorText() const { return error_->text(); }

void AuditDialog::setFilter(const QString& since, const QString& account, const QString& action) {
  since_->setText(since);
  account_->setText(account);
  action_->setText(action);
  refresh();
}

archive::AuditFilter AuditDialog::filter() const {
  archive::AuditFilter f;
  if (!since_->text().trimmed().isEmpty()) f.since_ms = archive::parseUtc(since_->text().trimmed().toStdString());
  f.account = account_->text().trimmed().toStdString();
  f.action = action_->text().trimmed().toStdString();
  return f;
}

void AuditDialog::refresh() {
  table_->setRowCount(0);
  shown_.clear();
  try {
    shown_ = link_.audit(filter());
    table_->setRowCount(static_cast<int>(shown_.size()));
    for (size_t i = 0; i < shown_.size(); ++i) {
      const archive::AuditEntry& e = shown_[i];
      setRow(table_, static_cast<int>(i),
             {q(archive::formatUtc(e.time_ms)), q(e.level), q(e.component), q(e.thread), q(e.action), q(e.account),
              q(e.object), q(e.detail)});
      if (e.level != "info") {
        for (int c = 0; c < table_->columnCount(); ++c) table_->item(static_cast<int>(i), c)->setForeground(QColor("#d08020"));
      }
    }
    table_->resizeColumnsToContents();
    error_->clear();
  } catch (const std::exception& e) {
    error_->setText(e.what());
  }
}

QString AuditDialog::exportCsv(const QString& path) {
  try {
    io::writeFileAtomically(path.toStdString(), archive::AuditLog::toCsv(shown_));
    return "";
  } catch (const std::exception& e) {
    return e.what();
  }
}

void AuditDialog::browseExport() {
  const QString path = QFileDialog::getSaveFileName(this, "Export the audit log", "audit.csv", "CSV (*.csv)");
  if (path.isEmpty()) return;
  error_->setText(exportCsv(path));
}

}  // namespace geoyolo::rviz_panel
